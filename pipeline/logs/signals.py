"""Signals read from a log: per-signal sample times and values, and their validation.

Every check raises :class:`LogError` with one line ``<file>: <field> <where>: <problem>``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import PipelineError


class LogError(PipelineError):
    """A log file is unreadable or violates the log format."""


@dataclass(frozen=True)
class Signal:
    """Samples of one scalar signal: strictly increasing times t (s) and values (SI units)."""

    t: np.ndarray
    values: np.ndarray


ANGLE_NOISE = 0.1  # rad: a step an angle may take beyond its plausible rate (sensor noise)


def check_signal(source: str, name: str, t: np.ndarray, values: np.ndarray, where: str,
                 plausible: tuple[float, float] | None, angle: bool = False,
                 max_rate: float | None = None) -> Signal:
    """Validate one signal; ``where`` names the unit of position (``row`` or ``message``).

    An ``angle`` may wrap at ±π; otherwise it moves between consecutive samples by at most
    min(π, 2 · ``max_rate`` · Δt + ``ANGLE_NOISE``) (π alone without a rate: a larger step cannot
    be told from a smaller one the other way round). A larger jump is a unit change (degrees).
    """
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if t.size == 0:
        raise LogError(f"{source}: {name}: no samples")
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        raise LogError(f"{source}: time {where} {bad_t[0]}: not finite ({float(t[bad_t[0]])})")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise LogError(f"{source}: {name} {where} {bad[0]}: value {float(values[bad[0]])} is not finite")
    dt = np.diff(t)
    dup = np.flatnonzero(dt == 0)
    if dup.size:
        raise LogError(f"{source}: {name} {where} {dup[0] + 1}: duplicate timestamp {float(t[dup[0] + 1])}")
    back = np.flatnonzero(dt < 0)
    if back.size:
        raise LogError(f"{source}: {name} {where} {back[0] + 1}: timestamp {float(t[back[0] + 1])} goes back "
                       f"(previous {float(t[back[0]])}); timestamps must increase")
    if plausible is not None:
        lo, hi = plausible
        out = np.flatnonzero((values < lo) | (values > hi))
        if out.size:
            raise LogError(f"{source}: {name} {where} {out[0]}: value {float(values[out[0]])} outside the "
                           f"plausible range [{lo}, {hi}]")
    if angle:
        _check_angle_steps(source, name, t, values, where, max_rate)
    return Signal(t=t, values=values)


def _check_angle_steps(source: str, name: str, t: np.ndarray, values: np.ndarray, where: str,
                       max_rate: float | None) -> None:
    d, dt = np.diff(values), np.diff(t)
    inside = np.abs(values) <= np.pi + 1e-6
    wraps = (np.abs(d) > np.pi) & inside[:-1] & inside[1:]  # from near ±π to near ∓π
    step = np.where(wraps, np.abs(np.abs(d) - 2 * np.pi), np.abs(d))
    limit = np.full(d.shape, np.pi) if max_rate is None else np.minimum(np.pi, 2 * max_rate * dt + ANGLE_NOISE)
    bad = np.flatnonzero(step > limit)
    if bad.size:
        k = int(bad[0])
        rate = "" if max_rate is None else f", from a plausible rate of {max_rate:g} rad/s"
        raise LogError(f"{source}: {name} {where} {k + 1}: jumps from {float(values[k]):.6g} to "
                       f"{float(values[k + 1]):.6g} in {float(dt[k]):.3g} s, more than {float(limit[k]):.3g} rad"
                       f"{rate} (units changed mid-log, degrees?)")
