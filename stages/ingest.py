"""ingest: robot logs → the same ``transitions`` artifact as collect (later stages can't tell).

Reads every file of ``system.logs`` (CSV, Parquet, MCAP, ROS 2 bag), validates each signal,
resamples onto the control period of each ``method: logs`` dataset and writes
``data/<system>/collect/<dataset>.parquet``. Any problem is one ``error:`` line naming the file;
nothing is written then, and the logs are only ever read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline import artifacts
from pipeline.errors import ConfigError
from pipeline.logs.readers import SignalSource, read_signals
from pipeline.logs.resample import resample_transitions
from stages import common


def run(cfg) -> None:
    logs = cfg.system.logs
    if logs is None or not logs.files:
        raise ConfigError(f"system '{cfg.system.name}' has no system.logs.files to ingest")
    system = common.system_model(cfg)
    names = list(system.state_names) + list(system.input_names)
    unmapped = [n for n in names if n not in logs.signals]
    if unmapped:
        raise ConfigError(f"system.logs.signals: no mapping for {unmapped}")
    mapping = {n: SignalSource(**common.plain(logs.signals[n])) for n in names}
    plausible = {n: tuple(v) for n, v in common.plain(logs.plausible).items()}
    files = [Path(f) for f in logs.files]
    signals = [read_signals(f, mapping, time_column=logs.time_column, time_scale=logs.time_scale,
                            plausible=plausible) for f in files]
    datasets = [n for n in cfg.system.datasets if cfg.system.datasets[n].method == "logs"]
    if not datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset with method: logs")
    for name in datasets:
        ds = cfg.system.datasets[name]
        parts = [resample_transitions(sig, system.state_names, system.input_names, ds.period, logs.split_gap_s,
                                      logs.max_gap_s, system.angle_states, source=str(f),
                                      command_latency=logs.command_latency_s)
                 for f, sig in zip(files, signals)]
        x = np.concatenate([p[0] for p in parts])[: ds.n]
        u = np.concatenate([p[1] for p in parts])[: ds.n]
        x_next = np.concatenate([p[2] for p in parts])[: ds.n]
        segments = sum(len(np.unique(p[3])) for p in parts)
        frame = artifacts.transitions_frame(x, u, x_next, np.arange(len(x)))
        meta = {"system": cfg.system.name, "dataset": name, "period": ds.period, "method": "logs",
                "state_names": list(system.state_names), "input_names": list(system.input_names),
                "angle_states": list(system.angle_states), "source": "logs",
                "logs": [f.as_posix() for f in files], "segments": segments}
        inputs = [_content_file(f) for f in files]
        artifacts.write_artifact(common.collected(cfg, name), frame, artifacts.TRANSITIONS,
                                 config={"logs": common.plain(logs), "dataset": common.plain(ds)},
                                 inputs=[p for group in inputs for p in group], meta=meta)
        print(f"ingest: {name}: {len(x)} transitions of {ds.period} s in {segments} segment(s) from "
              f"{len(files)} log(s) -> {common.collected(cfg, name)}")


def _content_file(path: Path) -> list[Path]:
    """The files whose bytes define a log (a bag directory's members, sorted)."""
    return sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
