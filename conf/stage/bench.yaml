name: bench
description: time the controller step (fast path vs the paper's formulation) and the GP fit
