"""Metrics computed from arrays: phase-plot accuracy, time to reach and hold a target."""

from __future__ import annotations

import numpy as np

from pipeline.systems.base import wrap_angle


def phase_errors(xdot_true: np.ndarray, xdot_est: np.ndarray) -> dict[str, float]:
    """Point-wise e_i = ‖ẋ_true,i − ẋ_est,i‖₂ and the summaries

    rms_error = √(mean e²), rms_true_field = √(mean ‖ẋ_true‖²), rel_rms_error = their ratio.
    """
    err = np.linalg.norm(xdot_true - xdot_est, axis=1)
    rms = float(np.sqrt(np.mean(err**2)))
    field = float(np.sqrt(np.mean(np.sum(xdot_true**2, axis=1))))
    return {"rms_error": rms, "rms_true_field": field, "rel_rms_error": rms / field,
            "max_error": float(err.max())}


def within_tolerance(x: np.ndarray, target, tolerance, angle_indices) -> np.ndarray:
    """Per row: |x − target| < tolerance in every coordinate (angles compared wrapped)."""
    diff = x - np.asarray(target, dtype=np.float64)
    for i in angle_indices:
        diff[:, i] = wrap_angle(diff[:, i])
    return np.all(np.abs(diff) < np.asarray(tolerance, dtype=np.float64), axis=1)


def time_to_hold(t: np.ndarray, inside: np.ndarray, period: float) -> float | None:
    """First time from which ``inside`` holds until the end of the run, or None.

    ``inside[k]`` refers to the state reached at t[k] + period.
    """
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else outside[-1] + 1
    return float(t[first] + period)


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % for the default z):

    .. math:: \\frac{\\hat p + z^2/2n \\pm z\\sqrt{\\hat p(1-\\hat p)/n + z^2/4n^2}}{1 + z^2/n},
              \\quad \\hat p = k/n.

    Unlike the normal approximation it stays inside [0, 1] and is not empty at k = 0 or k = n."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"wilson_interval: need 0 <= successes <= trials, trials > 0; got {successes}/{trials}")
    n, p = float(trials), successes / trials
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, float(centre - half)), min(1.0, float(centre + half))
