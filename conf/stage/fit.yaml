name: fit
description: fit one GP per output dimension
