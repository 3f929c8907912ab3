"""Signals → transitions on the control grid, with the sample-and-hold convention.

Grid t_k = t_0 + kT from the first instant every signal has started to the last at which every
signal still runs. At each grid point:

- states are interpolated linearly between their neighbouring samples (angles unwrapped first),
- inputs take the last command logged at or before t_k + latency (the command held over
  [t_k, t_{k+1}); ``command_latency`` covers loggers that stamp a command when it is sent,
  a little after the state it answers).

A gap between consecutive samples of any signal longer than ``split_gap`` splits the log:
no transition spans it. A gap longer than ``max_gap`` is an error (a broken log, not a pause).
Transitions are (x_k, u_k, x_{k+1}) for consecutive grid points of one segment.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.logs.signals import LogError, Signal


def resample_transitions(signals: Mapping[str, Signal], state_names: Sequence[str], input_names: Sequence[str],
                         period: float, split_gap: float, max_gap: float, angle_states: Sequence[str] = (),
                         source: str = "log", command_latency: float = 0.0):
    """Returns x (n, nx), u (n, nu), x_next (n, nx), segment (n,) and the grid start time."""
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
    u = np.column_stack([_hold(signals[n], grid + command_latency) for n in input_names])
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


def rate_hint(signals: Mapping[str, Signal], period: float, split_gap: float) -> str:
    """A hint to check ``logs.time_scale`` when the median sample interval is implausible: above
    ``split_gap`` (every step would split the log) or below period / 100; else ""."""
    steps = [np.diff(s.t) for s in signals.values() if s.t.size > 1]
    if not steps:
        return ""
    dt = float(np.median(np.concatenate(steps)))
    if period / 100 <= dt <= split_gap:
        return ""
    return (f"; the median sample interval is {dt:.3g} s ({1 / dt:.3g} Hz): check logs.time_scale "
            "(times x time_scale must be seconds: 0.001 for a log stamped in milliseconds)")


def _interpolate(sig: Signal, grid: np.ndarray, angle: bool) -> np.ndarray:
    values = np.unwrap(sig.values) if angle else sig.values
    return np.interp(grid, sig.t, values)


def _hold(sig: Signal, grid: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(sig.t, grid + 1e-12, side="right") - 1
    return sig.values[np.clip(idx, 0, None)]


def _crosses_gap(t: np.ndarray, grid: np.ndarray, split_gap: float) -> np.ndarray:
    """For each grid interval: does it overlap a gap between samples longer than split_gap?"""
    gaps = np.flatnonzero(np.diff(t) > split_gap)
    out = np.zeros(len(grid) - 1, dtype=bool)
    for g in gaps:
        a, b = t[g], t[g + 1]
        out |= (grid[1:] > a) & (grid[:-1] < b)
    return out
