"""ingest: robot logs → the same ``transitions`` artifact as collect (later stages can't tell).

Reads every file of ``system.logs`` (CSV, Parquet, MCAP, ROS 2 bag), validates each signal,
resamples onto the control period of each ``method: logs`` dataset and writes
``data/<system>/collect/<dataset>.parquet``. Any problem is one ``error:`` line naming the file;
nothing is written then, and the logs are only ever read. An angle's plausible rate is the
plausible range of ``<angle>_dot`` where ``logs.plausible`` lists it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline import artifacts
from pipeline.config import ClusterMethod
from pipeline.errors import ConfigError
from pipeline.logs.readers import SignalSource, read_signals
from pipeline.logs.resample import rate_hint, resample_transitions
from pipeline.logs.signals import LogError
from stages import common

MIN_TRANSITIONS = 2  # a GP fit needs a spread of points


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
    rates = {n: max(map(abs, plausible[f"{n}_dot"])) if f"{n}_dot" in plausible else None
             for n in system.angle_states}
    files = [Path(f) for f in logs.files]
    signals = [read_signals(f, mapping, time_column=logs.time_column, time_scale=logs.time_scale,
                            plausible=plausible, angles=rates) for f in files]
    datasets = [n for n in cfg.system.datasets if cfg.system.datasets[n].method == "logs"]
    if not datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset with method: logs")
    for name in datasets:
        ds = cfg.system.datasets[name]
        parts = [resample_transitions(sig, system.state_names, system.input_names, ds.period, logs.split_gap_s,
                                      logs.max_gap_s, system.angle_states, source=str(f),
                                      command_latency=logs.command_latency_s)
                 for f, sig in zip(files, signals)]
        _enough(name, ds, sum(len(p[0]) for p in parts), files, signals, logs.split_gap_s)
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


def _enough(name: str, ds, count: int, files, signals, split_gap: float) -> None:
    """The logs give at least the transitions dataset ``name`` needs (its n_clusters, or 2)."""
    agglomerative = ds.cluster == ClusterMethod.agglomerative
    need = ds.n_clusters if agglomerative else MIN_TRANSITIONS
    if count >= need:
        return
    why = f"cluster: agglomerative into n_clusters = {need}" if agglomerative else "a GP fit needs 2"
    hint = next((h for h in (rate_hint(s, ds.period, split_gap) for s in signals) if h), "")
    raise LogError(f"{', '.join(map(str, files))}: {count} transition(s) at the {ds.period} s period of dataset "
                   f"'{name}', fewer than the {need} it needs ({why}){hint}")


def _content_file(path: Path) -> list[Path]:
    """The files whose bytes define a log (a bag directory's members, sorted)."""
    return sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
