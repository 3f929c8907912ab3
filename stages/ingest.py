"""ingest: robot logs → the same ``transitions`` artifact as collect (later stages can't tell).

Reads every file of ``system.logs`` (CSV, Parquet, MCAP, ROS 2 bag), validates each signal,
resamples onto the control period of each ``method: logs`` dataset (inputs per
``logs.commands``: averaged over each interval or held) and writes
``data/<system>/collect/<dataset>.parquet``. Any problem is one ``error:`` line naming the file;
nothing is written then, and the logs are only ever read. Each signal's median sample rate is
printed; an implausible one (below 1 Hz, above 100 kHz) is a ``warning:`` line to check
``logs.time_scale``. An angle's plausible rate is the
plausible range of ``<angle>_dot`` where ``logs.plausible`` lists it.
"""

from __future__ import annotations

import logging

import numpy as np

from pipeline import artifacts
from pipeline.config import ClusterMethod
from pipeline.errors import ConfigError
from pipeline.logs.resample import rate_hint
from pipeline.logs.signals import LogError
from pipeline.logs.transitions import LogSignals
from stages import factories

log = logging.getLogger(__name__)

MIN_TRANSITIONS = 2  # a GP fit needs a spread of points


def run(cfg) -> None:
    logs = cfg.system.logs
    if logs is None or not logs.files:
        raise ConfigError(f"system '{cfg.system.name}' has no system.logs.files to ingest")
    system = factories.coordinates(cfg)
    read = LogSignals(logs.files, factories.plain(logs), system)
    for line in read.warnings():
        log.warning(f"ingest: warning: {line}")
    sample_rates = read.rates()
    log.info("ingest: median sample rates: " + ", ".join(f"{n} {r['hz']:.4g} Hz ({r['samples']} samples)"
                                                     for n, r in sample_rates.items()))
    datasets = [n for n in cfg.system.datasets if cfg.system.datasets[n].method == "logs"]
    if not datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset with method: logs")
    for name in datasets:
        ds = cfg.system.datasets[name]
        x, u, x_next, segment = read.transitions(ds.period)
        _enough(name, ds, len(x), read.files, read.signals, logs.split_gap_s)
        x, u, x_next = x[: ds.n], u[: ds.n], x_next[: ds.n]
        frame = artifacts.transitions_frame(x, u, x_next, np.arange(len(x)))
        meta = {"system": cfg.system.name, "dataset": name, "period": ds.period, "method": "logs",
                "state_names": list(system.state_names), "input_names": list(system.input_names),
                "angle_states": list(system.angle_states), "source": "logs", **read.summary(ds.period, segment)}
        out = factories.catalog(cfg).transitions(name)
        artifacts.write_artifact(out, frame, artifacts.TRANSITIONS,
                                 config={"logs": factories.plain(logs), "dataset": factories.plain(ds)},
                                 inputs=read.content_files(), meta=meta)
        log.info(f"ingest: {name}: {len(x)} transitions of {ds.period} s in {meta['segments']} segment(s) from "
                 f"{len(read.files)} log(s), {_commands_text(ds.period, meta)} -> {out}")


def _commands_text(period: float, meta: dict) -> str:
    per = f"median {meta['commands_per_interval']:.1f} commands per interval"
    averaged, inputs = meta["averaged_inputs"], meta["input_names"]
    if not averaged:
        return f"commands held ({per}{': nothing to average' if meta['commands'] == 'average' else ''})"
    which = "" if averaged == inputs else f" ({', '.join(averaged)}; the others held)"
    return f"commands averaged over each {period} s interval{which} ({per})"


def _enough(name: str, ds, count: int, files, signals, split_gap: float) -> None:
    """The logs give at least the transitions dataset ``name`` needs (its n_clusters, or 2)."""
    selects = ds.cluster in (ClusterMethod.agglomerative, ClusterMethod.variance)
    need = max(ds.n_clusters, ds.variance_pilot if ds.cluster == ClusterMethod.variance else 0) if selects \
        else MIN_TRANSITIONS
    if count >= need:
        return
    why = (f"cluster: {ds.cluster} into n_clusters = {ds.n_clusters}"
           + (f", its pilot GP on variance_pilot = {ds.variance_pilot}" if ds.cluster == ClusterMethod.variance else "")
           if selects else "a GP fit needs 2")
    hint = next((h for h in (rate_hint(s, ds.period, split_gap) for s in signals) if h), "")
    raise LogError(f"{', '.join(map(str, files))}: {count} transition(s) at the {ds.period} s period of dataset "
                   f"'{name}', fewer than the {need} it needs ({why}){hint}")

