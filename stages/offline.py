"""offline: open-loop prediction errors on held-out logs, before the loop is ever closed.

For each scored dataset (``system.offline.datasets``; empty: every ``method: logs`` one), the
models below are rolled out H steps open loop, for every H of ``system.offline.horizons``, from every
window of the held-out logs with the logged inputs, and scored per state (RMS at step H, and
that RMS over the std of the state's logged H-step change x_{k+H} − x_k; angles wrapped;
definitions in pipeline/prediction.py):

- ``gp``: the GP fitted on the dataset (``fit``); ``gp_affine``, its affine-mean variant
  (``model.affine_mean_gp``); ``gp_residual``, the nominal model plus a GP of its residual
  (``system.residual_gp``);
- ``affine``: the least-squares baseline Δx ≈ W s + b that ``fit`` fitted beside the GP on the
  same training points and layout (``model.affine_ridge``; :class:`pipeline.records.AffineModel`);
- ``nominal``: the analytic model ``system.model`` (RK4 over the period), when the system has one.

The held-out logs ``system.offline.files`` are read as ``stage=ingest`` reads ``system.logs``
(the same mapping, time, gap and plausibility settings; pipeline/logs/transitions.py) and
resampled onto each dataset's period. Writes ``<data>/<system>/offline/<dataset>.parquet``
(:class:`pipeline.records.PredictionErrors`) and nothing else; a bad log, a horizon longer than
every held-out segment or a missing model is one ``error:`` line, and then nothing is written.
"""

from __future__ import annotations

import logging

import numpy as np

from pipeline.errors import ArtifactError, ConfigError
from pipeline.logs.signals import LogError
from pipeline.logs.transitions import LogSignals
from pipeline.prediction import horizon_errors, window_starts
from pipeline.records import PredictionErrors
from stages import factories

log = logging.getLogger(__name__)

NORMALISATION = "rmse / population std of the held-out H-step change x[k+H] - x[k] over the same windows"


def scored_datasets(cfg) -> list[str]:
    """``system.offline.datasets``, or every ``method: logs`` dataset when it is empty."""
    named = list(cfg.system.offline.datasets)
    return named or [n for n in cfg.system.datasets if cfg.system.datasets[n].method == "logs"]


def run(cfg) -> None:
    off, sc = cfg.system.offline, cfg.system
    if off is None or not off.files:
        raise ConfigError(f"system '{sc.name}' has no system.offline.files (held-out logs) to score on")
    if sc.logs is None:
        raise ConfigError("system.offline: reads its held-out logs with system.logs' signal mapping, which is null")
    coords, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    horizons = [int(h) for h in off.horizons]
    read = LogSignals(off.files, factories.plain(sc.logs), coords)
    for line in read.warnings():
        log.warning(f"offline: warning: {line}")
    held: dict[float, tuple] = {}  # period -> held-out (x, u, x_next, segment)
    records = []
    for name in scored_datasets(cfg):
        ds = factories.dataset_config(cfg, name)
        if ds.period not in held:
            held[ds.period] = read.transitions(ds.period)
        x, u, x_next, segment = held[ds.period]
        _enough(name, ds.period, segment, max(horizons), read.files)
        gp_path = catalog.gp_model(name)
        gp = factories.read_gp_model(cfg, gp_path)
        if not np.isclose(gp.meta["period"], ds.period, rtol=0, atol=1e-12):
            raise ArtifactError(f"{gp_path}: fitted at a period of {gp.meta['period']} s, dataset '{name}' has "
                                f"{ds.period} s: run stage=fit again")
        fitted = [m for m in factories.fitted_models(cfg, name) if m != "gp"]
        models = {"gp": gp.dynamics(),
                  **{m: factories.dynamics_for(cfg, m, name, ds.period, "offline") for m in fitted}}
        if sc.model is not None:
            models["nominal"] = factories.analytic_dynamics(cfg, ds.period)
        rows, means = [], {}
        for model, dyn in models.items():
            for h in horizons:
                err = horizon_errors(dyn, x, u, x_next, segment, h, coords.angle_indices)
                rows += [{"dataset": name, "model": model, "horizon": h, "state": state, "rmse": float(err.rmse[i]),
                          "normalised_rmse": float(err.normalised[i]), "n": err.n}
                         for i, state in enumerate(coords.state_names)]
                means[model, h] = float(np.nanmean(err.normalised)) if np.isfinite(err.normalised).any() else np.nan
        summary = read.summary(ds.period, segment)
        meta = {"system": sc.name, "dataset": name, "period": ds.period, "state_names": list(coords.state_names),
                "input_names": list(coords.input_names), "angle_states": list(coords.angle_states),
                "models": list(models), "horizons": horizons, "normalisation": NORMALISATION,
                "n_train": len(gp.s), "n_transitions": len(x), **summary}
        config = {"offline": factories.plain(off), "logs": factories.plain(sc.logs), "dataset": factories.plain(ds),
                  "model": sc.model, "params": factories.plain(sc.params) if sc.model is not None else None,
                  "true_model_substeps": (sc.closed_loop.true_model_substeps if sc.closed_loop is not None else None)}
        inputs = [p for m in ("gp", *fitted) for p in factories.model_inputs(cfg, m, name)] + read.content_files()
        records.append((name, PredictionErrors(rows, meta), config, inputs, means))
    for name, record, config, inputs, means in records:  # written once every dataset is scored
        out = record.write(catalog.prediction_errors(name), config=config, inputs=inputs)
        text = "; ".join(f"{m} " + ", ".join(f"H{h} {means[m, h]:.3g}" for h in horizons)
                         for m in record.meta["models"])
        log.info(f"offline: {name}: {record.meta['n_transitions']} held-out transitions in {record.meta['segments']} "
                 f"segment(s), normalised RMS (mean over states): {text} -> {out}")


def _enough(name: str, period: float, segment: np.ndarray, horizon: int, files) -> None:
    """The held-out logs have at least one window of ``horizon`` transitions inside one segment."""
    if window_starts(segment, horizon).size:
        return
    longest = int(np.bincount(segment).max()) if segment.size else 0
    raise LogError(f"{', '.join(map(str, files))}: no {horizon} consecutive transitions in one segment at the "
                   f"{period} s period of dataset '{name}' (the longest segment has {longest}): shorten "
                   "system.offline.horizons or log longer")
