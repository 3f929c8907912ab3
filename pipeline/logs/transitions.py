"""Log files → transitions on one control period: what every stage that reads robot logs shares.

``stage=ingest`` (the training transitions) and ``stage=offline`` (held-out logs) read and resample
logs the same way, here. Each file is read and validated under one ``system.logs`` config (its
signal mapping, time settings and plausible ranges; :func:`pipeline.logs.readers.read_signals`),
resampled onto the period (:func:`pipeline.logs.resample.resample_transitions`: states
interpolated, inputs per ``logs.commands``, split gaps cut the log), and the files are
concatenated in the order given. Segments (runs of consecutive transitions with no split gap)
are numbered 0, 1, … over all the files, so no two files share one: within a segment,
``x_next[k] == x[k + 1]``, and a window of consecutive transitions never crosses a gap or passes
from one log into the next.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import ConfigError
from pipeline.logs.readers import SignalSource, read_signals
from pipeline.logs.resample import averages, median_interval, rate_warnings, resample_transitions
from pipeline.logs.signals import Signal

if TYPE_CHECKING:
    from pipeline.systems.base import Coordinates


class LogSignals:
    """The validated signals of ``files``, read once under ``logs`` (a plain ``system.logs`` dict;
    its own ``files`` are ignored) for the coordinates ``coords``.

    A missing mapping is a :class:`ConfigError`; a bad log a one-line
    :class:`pipeline.logs.signals.LogError` naming the file.
    """

    def __init__(self, files: Sequence[str | Path], logs: Mapping, coords: Coordinates):
        self.names = list(coords.state_names) + list(coords.input_names)
        unmapped = [n for n in self.names if n not in logs["signals"]]
        if unmapped:
            raise ConfigError(f"system.logs.signals: no mapping for {unmapped}")
        mapping = {n: SignalSource(**logs["signals"][n]) for n in self.names}
        plausible = {n: tuple(v) for n, v in logs["plausible"].items()}
        # An angle's plausible rate is the plausible range of <angle>_dot where listed.
        rates = {n: max(map(abs, plausible[f"{n}_dot"])) if f"{n}_dot" in plausible else None
                 for n in coords.angle_states}
        self.logs, self.coords = logs, coords
        self.files = [Path(f) for f in files]
        self.signals: list[dict[str, Signal]] = [
            read_signals(f, mapping, time_column=logs["time_column"], time_scale=logs["time_scale"],
                         plausible=plausible, angles=rates) for f in self.files]

    def warnings(self) -> list[str]:
        """One line per signal of a file whose median rate is implausible (check ``logs.time_scale``)."""
        return [line for f, sig in zip(self.files, self.signals) for line in rate_warnings(sig, str(f))]

    def rates(self) -> dict[str, dict]:
        """Per signal over all files: the median sample rate (Hz, 0 without two samples) and the sample count."""
        out = {}
        for n in self.names:
            dt = median_interval([s[n] for s in self.signals])
            out[n] = {"hz": 1.0 / dt if dt else 0.0, "samples": int(sum(s[n].t.size for s in self.signals))}
        return out

    def commands(self, period: float) -> dict:
        """The median commands per interval of all inputs, and the inputs averaged in some file."""
        mode, inputs = self.logs["commands"], self.coords.input_names
        dt = median_interval([s[n] for s in self.signals for n in inputs])
        return {"commands_per_interval": period / dt if dt else 0.0,
                "averaged_inputs": [n for n in inputs if any(averages(s[n], period, mode) for s in self.signals)]}

    def parts(self, period: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Per file: x (n, nx), u (n, nu), x_next (n, nx) and its own segment numbers (n,) from 0."""
        lg, c = self.logs, self.coords
        return [resample_transitions(sig, c.state_names, c.input_names, period, lg["split_gap_s"], lg["max_gap_s"],
                                     c.angle_states, source=str(f), command_latency=lg["command_latency_s"],
                                     commands=lg["commands"])[:4]
                for f, sig in zip(self.files, self.signals)]

    def transitions(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """x, u, x_next of every file in order, and segment (n,): numbered 0, 1, … over all files."""
        parts = self.parts(period)
        offsets = np.cumsum([0] + [len(np.unique(p[3])) for p in parts])
        segment = np.concatenate([p[3] + off for p, off in zip(parts, offsets)]).astype(np.int64)
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3)) + (segment,)

    def summary(self, period: float, segment: np.ndarray) -> dict:
        """The files, segment count, command mode, rates and command statistics (for an artifact's meta)."""
        return {"logs": [f.as_posix() for f in self.files], "segments": int(len(np.unique(segment))),
                "commands": str(self.logs["commands"]), "rates": self.rates(), **self.commands(period)}

    def content_files(self) -> list[Path]:
        """The files whose bytes define the logs (a bag directory's members, sorted): provenance."""
        return [p for f in self.files for p in content_files(f)]


def content_files(path: Path) -> list[Path]:
    """The files whose bytes define a log (a bag directory's members, sorted)."""
    return sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]


def transitions_from_logs(files: Sequence[str | Path], logs: Mapping, coords: Coordinates, period: float):
    """Read ``files`` under ``logs`` (plain ``system.logs``) and resample them onto ``period``.

    Returns x (n, nx), u (n, nu), x_next (n, nx), segment (n,) (0, 1, … over all files) and a
    summary dict (:meth:`LogSignals.summary` plus ``warnings``: implausible sample rates).
    """
    read = LogSignals(files, logs, coords)
    x, u, x_next, segment = read.transitions(period)
    return x, u, x_next, segment, {**read.summary(period, segment), "warnings": read.warnings()}
