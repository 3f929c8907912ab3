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


def check_signal(source: str, name: str, t: np.ndarray, values: np.ndarray, where: str,
                 plausible: tuple[float, float] | None) -> Signal:
    """Validate one signal; ``where`` names the unit of position (``row`` or ``message``)."""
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
    return Signal(t=t, values=values)
