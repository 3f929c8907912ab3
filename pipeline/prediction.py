"""Open-loop prediction errors of a dynamics model on logged trajectories (``stage=offline``).

Logged transitions (x_k, u_k, x_next_k) come in segments, runs of consecutive control instants
(pipeline/logs/transitions.py): within a run, x_next_k = x_{k+1}. For a horizon H, a *window* is
a start k whose H transitions k, …, k+H−1 all lie in one run. From each window the model
``f`` (any ``predict(x, u) -> x⁺``, pipeline/dynamics.py) is rolled out open loop with the logged
inputs and compared with the logged state H steps on:

.. math::

    x̂_k = x_k, \\quad x̂_{k+j+1} = f(x̂_{k+j}, u_{k+j}) \\; (j = 0, …, H−1), \\qquad
    e_{k,i} = x̂_{k+H,i} − x_{k+H,i}, \\quad d_{k,i} = x_{k+H,i} − x_{k,i},

    \\mathrm{RMSE}_i = \\sqrt{\\tfrac1W \\textstyle\\sum_k e_{k,i}^2}, \\qquad
    σ_i = \\sqrt{\\tfrac1W \\textstyle\\sum_k (d_{k,i} − \\bar d_i)^2}, \\qquad
    \\mathrm{nRMSE}_i = \\mathrm{RMSE}_i / σ_i,

over the W windows, with x_{k+H} = x_next_{k+H−1}; for angle states both e and d are wrapped
into [−π, π). σ_i is the (population) std of the state's H-step change over the same windows, so
nRMSE_i = 1 is the error of predicting every window's change by the mean change, and the
"no change" guess x̂_{k+H} = x_k scores sqrt(1 + d̄_i²/σ_i²) ≥ 1; nRMSE_i is NaN where σ_i = 0.
H = 1 is the one-step error: f(x_k, u_k) against x_next_k over every transition.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.systems.base import wrap_angle


@dataclass(frozen=True)
class HorizonErrors:
    """Per-state errors of one model at one horizon over ``n`` windows (module docstring)."""

    horizon: int
    rmse: np.ndarray  # (nx,) RMS of e at step H
    normalised: np.ndarray  # (nx,) rmse / σ (NaN where σ = 0)
    change_std: np.ndarray  # (nx,) σ: std of the logged H-step change
    n: int  # windows W


def window_starts(segment: np.ndarray, horizon: int) -> np.ndarray:
    """Starts k (ascending) whose transitions k, …, k+horizon−1 share one run of ``segment``
    (a run: consecutive rows with the same label; the same label later again is another run)."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    segment = np.asarray(segment)
    n = segment.size
    if n < horizon:
        return np.zeros(0, dtype=np.int64)
    run = np.concatenate([[0], np.cumsum(segment[1:] != segment[:-1])])
    k = np.arange(n - horizon + 1)
    return k[run[k] == run[k + horizon - 1]]


def rollout(model, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x̂ after u.shape[1] open-loop steps of ``model`` from x0 (W, nx) with inputs u (W, H, nu): (W, nx)."""
    x = np.asarray(x0, dtype=np.float64)
    for j in range(u.shape[1]):
        x = model.predict(x, u[:, j])
    return x


def horizon_errors(model, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, segment: np.ndarray, horizon: int,
                   angle_indices: Sequence[int] = ()) -> HorizonErrors:
    """The H-step errors of ``model`` on logged transitions x (n, nx), u (n, nu), x_next (n, nx) in
    runs ``segment`` (n,); angle states (``angle_indices``) compared wrapped. With no window the
    arrays are NaN and n = 0."""
    starts = window_starts(segment, horizon)
    nx = x.shape[1]
    if starts.size == 0:
        nan = np.full(nx, np.nan)
        return HorizonErrors(horizon, nan, nan, nan, 0)
    steps = starts[:, None] + np.arange(horizon)[None, :]  # (W, H) transition rows of each window
    target, start = x_next[steps[:, -1]], x[starts]
    error = rollout(model, start, u[steps]) - target
    change = target - start
    angles = list(angle_indices)
    if angles:
        error[:, angles] = wrap_angle(error[:, angles])
        change[:, angles] = wrap_angle(change[:, angles])
    rmse = np.sqrt(np.mean(error**2, axis=0))
    sigma = change.std(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        normalised = np.where(sigma > 0, rmse / np.where(sigma > 0, sigma, 1.0), np.nan)
    return HorizonErrors(horizon, rmse, normalised, sigma, int(starts.size))
