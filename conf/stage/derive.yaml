name: derive
description: GP Jacobians to affine models; phase-plot accuracy
