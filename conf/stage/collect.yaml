name: collect
description: simulate the plant and record transitions
