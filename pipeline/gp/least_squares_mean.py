"""The least-squares prior mean (``fit_gps`` with ``mean="least_squares"``): the affine baseline's
line, with a first harmonic in the angles the data wrap around.

An angle s_i (i ∈ P, period p) whose training range max − min exceeds p/2 enters the line as
sin(2π s_i/p) and cos(2π s_i/p): across more than half the circle a slope is a saw tooth, not a
model of a periodic function (the pendulum's θ, sampled over the whole circle: with the slope the
swing-up failed on every seed). An angle the data cover over a smaller arc (the segway's yaw,
about ±0.3 rad) is sloped, as the affine baseline slopes it: there sin and cos are nearly
collinear with s_i and a constant, and a line in them is ill-posed (measured: with both
harmonics at 8 segway points the goal task failed on 9 of 10 seeds). So, with H the wrapped
angles,

.. math::

    h_o(s) = \\sum_{j∉H} W_{oj} s_j + \\sum_{i∈H} \\big(A_{oi} \\sin(2π s_i/p) + B_{oi} \\cos(2π s_i/p)\\big) + b_o,

fitted by :func:`pipeline.linear_model.fit_affine` (ridge, standardised features) on these
features and stored as :class:`pipeline.gp.kernel.AffineMeanHypers` (W zero on H; A, B zero on
P \\ H), so the posterior and the fast path take it as they take the integrated affine mean.
Where no angle wraps, h is exactly the affine baseline's line.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pipeline.gp.kernel import AffineMeanHypers
from pipeline.linear_model import fit_affine


def wrapped_dims(inputs: np.ndarray, periodic_dims, period: float) -> list[int]:
    """The periodic inputs whose training range (max − min) exceeds half a period."""
    s = np.asarray(inputs, dtype=np.float64)
    return [i for i in periodic_dims if np.ptp(s[:, i]) > period / 2]


def fit_least_squares_mean(inputs: np.ndarray, targets: np.ndarray, periodic_dims, period: float,
                           ridge: float) -> tuple[AffineMeanHypers, np.ndarray]:
    """The line h (module docstring) of targets (n, n_out) on inputs (n, d), and h at the inputs (n, n_out)."""
    s, y = np.asarray(inputs, dtype=np.float64), np.asarray(targets, dtype=np.float64)
    wrapped = wrapped_dims(s, periodic_dims, period)
    sloped = [j for j in range(s.shape[1]) if j not in wrapped]
    angle = 2 * math.pi * s[:, wrapped] / period
    features = np.column_stack([s[:, sloped], np.sin(angle), np.cos(angle)])
    line = fit_affine(features, y, ridge)
    n_out, k = line.n_out, len(sloped)
    weight = np.zeros((n_out, s.shape[1]))
    weight[:, sloped] = line.W[:, :k]
    sin, cos = np.zeros((n_out, len(periodic_dims))), np.zeros((n_out, len(periodic_dims)))
    columns = [list(periodic_dims).index(i) for i in wrapped]
    sin[:, columns] = line.W[:, k:k + len(wrapped)]
    cos[:, columns] = line.W[:, k + len(wrapped):]
    mean = AffineMeanHypers(weight=torch.as_tensor(weight), sin=torch.as_tensor(sin), cos=torch.as_tensor(cos),
                            bias=torch.as_tensor(line.b))
    return mean, line.mean(features)
