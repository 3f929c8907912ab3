"""fit: one exact GP per state dimension on s = [x; u][gp_inputs], targets Δx = x_next − x.

With ``model.affine_mean_gp``, a second GP with the affine prior mean and lengthscales bounded
relative to the data's spread (closed-loop model ``gp_affine``). With ``system.residual_gp``, a GP
of the analytic model's residual x_next − F(x, u) (``gp_residual``; prior mean ``model.residual_mean``). Beside them, the affine
least-squares baseline Δx ≈ W s + b on the same points and layout
(``model.affine_ridge``), so every experiment can say what a line already does.
"""

from __future__ import annotations

import logging

import numpy as np

from pipeline.config import GPMean, lengthscale_bounds
from pipeline.gp.fit import FitSettings
from pipeline.gp.training import fit_record
from pipeline.linear_model import fit_affine
from pipeline.records import AffineModel
from stages import factories

log = logging.getLogger(__name__)


def _settings(cfg, mean: str, dataset: str) -> FitSettings:
    """The GP fit's settings for prior mean ``mean`` (its lengthscale band from model.lengthscale_bounds)."""
    m = cfg.model
    return FitSettings(restarts=m.restarts, max_iter=m.max_iter, noise_floor=m.noise_floor, noise_init=m.noise_init,
                       period=m.periodic_period, seed=cfg.seed, workers=m.workers, mean=mean, engine=str(m.engine),
                       lengthscale_bounds=lengthscale_bounds(m, mean),
                       progress=f"fit {cfg.system.name}/{dataset}: {mean}-mean GP (output, restart)")


def _residual_of(cfg) -> dict:
    """The analytic model a residual GP corrects (its RK4 map over each dataset's period)."""
    sc = cfg.system
    return {"model": sc.model, "params": factories.plain(sc.params), "substeps": factories.true_model_substeps(cfg)}


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    system, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    gps = [(catalog.gp_model, str(cfg.model.mean), None)]
    if cfg.model.affine_mean_gp:
        gps.append((catalog.gp_affine_model, GPMean.affine.value, None))
    if cfg.system.residual_gp:
        gps.append((catalog.gp_residual_model, str(cfg.model.residual_mean), _residual_of(cfg)))
    for name in cfg.system.datasets:
        ds = factories.dataset_config(cfg, name)
        src = catalog.clustered(name)
        data = factories.read_transitions(cfg, src)
        x, u, x_next = data.x, data.u, data.x_next
        config = {"seed": cfg.seed, "gp_inputs": list(ds.gp_inputs), "gp_outputs": factories.plain(ds.gp_outputs)}
        for path, mean, residual_of in gps:
            record = fit_record(x, u, x_next, system, list(ds.gp_inputs), factories.plain(ds.gp_outputs), ds.period,
                                _settings(cfg, mean, name), name, residual_of)
            out = path(name)
            extra = {} if residual_of is None else {"residual_of": residual_of}
            record.write(out, config={"model": {**factories.plain(cfg.model), "mean": mean}, **config, **extra},
                         inputs=[src])
            what = f"{mean} mean" + ("" if residual_of is None else f", residual of {residual_of['model']}")
            log.info(f"fit: {name}: {len(record.s)} points, {what}, "
                     f"-mll/pt {np.round(record.meta['neg_mll_per_point'], 3).tolist()} -> {out}")
            if residual_of is None:
                s, y, meta = record.s, record.y, record.meta
        layout = {k: meta[k] for k in ("gp_inputs", "input_index", "output_index", "kinematics", "state_names",
                                       "input_names", "angle_states", "period", "dataset")}
        affine = fit_affine(s, y, cfg.model.affine_ridge)
        out = catalog.affine_model(name)
        AffineModel(s, y, {**layout, "fit": affine.to_dict(), "ridge": cfg.model.affine_ridge}).write(
            out, config={"affine_ridge": cfg.model.affine_ridge, **config}, inputs=[src])
        log.info(f"fit: {name}: affine least squares (ridge {cfg.model.affine_ridge:g}) -> {out}")
