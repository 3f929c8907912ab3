"""Signals → transitions on the control grid, with the sample-and-hold convention.

Grid t_k = t_0 + kT from the first instant every signal has started to the last at which every
signal still runs. At each grid point:

- states are interpolated linearly between their neighbouring samples (angles unwrapped first),
- inputs (``commands``): each logged command c_j holds over [s_j, s_{j+1}) (s_j its stamp) until
  the next one; with L = ``command_latency`` (loggers that stamp a command when it is sent, a
  little after the state it answers),

  - ``hold``: u_k = c(t_k + L), the last command logged at or before t_k + L;
  - ``average``: the time-weighted mean over the interval, u_k = (1/T) ∫ c(t) dt over
    [t_k + L, t_{k+1} + L): exactly the held c_j when one command covers the interval.

  An input whose median sample interval is at least T / ``ONE_PER_INTERVAL`` (one command per
  interval: the control rate or slower) is held in either mode. There is nothing to average,
  and L then only picks the command that answers t_k (a tolerance for its stamp, as in
  ``hold``): averaging would blend in the next command by L minus the true stamp lag.

A gap between consecutive samples of any signal longer than ``split_gap`` splits the log:
no transition spans it. A gap longer than ``max_gap`` is an error (a broken log, not a pause).
Transitions are (x_k, u_k, x_{k+1}) for consecutive grid points of one segment.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from pipeline.logs.signals import LogError, Signal

COMMAND_MODES = ("average", "hold")  # pipeline.config.CommandMode
ONE_PER_INTERVAL = 1.05  # median commands per interval up to which an input is held (control rate, jitter)
PLAUSIBLE_INTERVAL = (1e-5, 1.0)  # s: a robot's signals are sampled between 1 Hz and 100 kHz
STAMP_TOL = 1e-12  # s: a stamp this close to an interval's boundary is on it


def resample_transitions(signals: Mapping[str, Signal], state_names: Sequence[str], input_names: Sequence[str],
                         period: float, split_gap: float, max_gap: float, angle_states: Sequence[str] = (),
                         source: str = "log", command_latency: float = 0.0, commands: str = "average"):
    """Returns x (n, nx), u (n, nu), x_next (n, nx), segment (n,) and the grid start time."""
    if commands not in COMMAND_MODES:
        raise ValueError(f"commands = {commands!r} is none of {COMMAND_MODES}")
    names = list(state_names) + list(input_names)
    for name in names:
        if name not in signals:
            raise LogError(f"{source}: missing signal '{name}'")
    for name in names:
        t = signals[name].t
        dt = np.diff(t)
        if dt.size and dt.max() > max_gap:
            k = int(np.argmax(dt))
            raise LogError(f"{source}: {name}: gap of {dt[k]:.3f} s after t = {t[k]:.3f} s exceeds "
                           f"max_gap_s = {max_gap}{rate_hint(signals, period, split_gap)}")
    # The grid starts when every state has a sample and every input a command for t_0; it ends
    # at the last instant every state has reached. A command holds for one period past its stamp.
    t0 = max([signals[n].t[0] for n in state_names] + [signals[n].t[0] - command_latency for n in input_names])
    t1 = min(signals[n].t[-1] for n in state_names)
    if t1 - t0 < period:
        raise LogError(f"{source}: the signals overlap for {max(t1 - t0, 0.0):.3f} s, less than one period"
                       f"{rate_hint(signals, period, split_gap)}")
    grid = t0 + period * np.arange(int(np.floor((t1 - t0) / period + 1e-9)) + 1)
    x = np.column_stack([_interpolate(signals[n], grid, n in angle_states) for n in state_names])
    u = np.column_stack([_average(signals[n], grid[:-1] + command_latency, grid[1:] + command_latency)
                         if averages(signals[n], period, commands) else _hold(signals[n], grid[:-1] + command_latency)
                         for n in input_names])
    broken = np.zeros(len(grid) - 1, dtype=bool)  # interval [t_k, t_{k+1}] crosses a split gap
    for name in state_names:
        broken |= _crosses_gap(signals[name].t, grid, split_gap)
    for name in input_names:
        broken |= _crosses_gap(signals[name].t - command_latency, grid, split_gap)
        broken |= grid[:-1] + command_latency >= signals[name].t[-1] + period  # past the last command
    keep = np.flatnonzero(~broken)
    # Segment k: the number of runs of broken intervals before it (a run is one gap).
    run_starts = np.cumsum(broken & ~np.concatenate([[False], broken[:-1]]))
    segment = run_starts[keep]
    if segment.size:
        segment = np.unique(segment, return_inverse=True)[1]  # 0, 1, 2, ... in order
    return x[keep], u[keep], x[keep + 1], segment, float(t0)


def averages(sig: Signal, period: float, commands: str) -> bool:
    """Whether input ``sig`` is averaged: ``commands == "average"`` and its median sample interval
    is below ``period / ONE_PER_INTERVAL`` (more than one command per interval)."""
    dt = median_interval([sig])
    return commands == "average" and dt is not None and period / dt > ONE_PER_INTERVAL


def median_interval(signals: Iterable[Signal]) -> float | None:
    """The median sample interval (s) of ``signals`` pooled; None when none has two samples."""
    steps = [np.diff(s.t) for s in signals if s.t.size > 1]
    return float(np.median(np.concatenate(steps))) if steps else None


def rate_hint(signals: Mapping[str, Signal], period: float, split_gap: float) -> str:
    """A hint to check ``logs.time_scale`` when the median sample interval is implausible: above
    ``split_gap`` (every step would split the log) or below period / 100; else ""."""
    hint = _time_scale_hint(median_interval(signals.values()), period / 100, split_gap)
    return f"; {hint}" if hint else ""


def rate_warnings(signals: Mapping[str, Signal], source: str) -> list[str]:
    """One line per signal whose median sample interval is outside ``PLAUSIBLE_INTERVAL``."""
    out = []
    for name, sig in signals.items():
        hint = _time_scale_hint(median_interval([sig]), *PLAUSIBLE_INTERVAL)
        if hint:
            out.append(f"{source}: {name}: {hint}")
    return out


def _time_scale_hint(dt: float | None, lo: float, hi: float) -> str:
    if dt is None or lo <= dt <= hi:
        return ""
    return (f"the median sample interval is {dt:.3g} s ({1 / dt:.3g} Hz): check logs.time_scale "
            "(times x time_scale must be seconds: 0.001 for a log stamped in milliseconds)")


def _interpolate(sig: Signal, grid: np.ndarray, angle: bool) -> np.ndarray:
    values = np.unwrap(sig.values) if angle else sig.values
    return np.interp(grid, sig.t, values)


def _hold(sig: Signal, grid: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(sig.t, grid + STAMP_TOL, side="right") - 1
    return sig.values[np.clip(idx, 0, None)]


def _average(sig: Signal, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean of the piecewise-constant ``sig`` over each [a_k, b_k) (the last command held on):
    Σ_j c_j |[s_j, s_{j+1}) ∩ [a_k, b_k)| / (b_k − a_k); the held c_j itself, bit for bit, where
    one command covers [a_k, b_k)."""
    t, c = sig.t, sig.values
    first = np.clip(np.searchsorted(t, a + STAMP_TOL, side="right") - 1, 0, None)  # in force at a_k
    last = np.maximum(np.searchsorted(t, b - STAMP_TOL, side="left") - 1, first)  # the last stamped before b_k
    counts = last - first + 1
    k = np.repeat(np.arange(len(a)), counts)  # one row per (interval, command) piece
    j = first[k] + np.arange(k.size) - np.repeat(np.cumsum(counts) - counts, counts)
    start = np.where(j == first[k], a[k], t[j])
    end = np.where(j == last[k], b[k], t[np.minimum(j + 1, t.size - 1)])
    mean = np.bincount(k, weights=c[j] * (end - start), minlength=len(a)) / (b - a)
    return np.where(counts == 1, c[first], mean)


def _crosses_gap(t: np.ndarray, grid: np.ndarray, split_gap: float) -> np.ndarray:
    """For each grid interval: does it overlap a gap between samples longer than split_gap?"""
    gaps = np.flatnonzero(np.diff(t) > split_gap)
    out = np.zeros(len(grid) - 1, dtype=bool)
    for g in gaps:
        a, b = t[g], t[g + 1]
        out |= (grid[1:] > a) & (grid[:-1] < b)
    return out
