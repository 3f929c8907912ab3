"""fit: one exact GP per state dimension on s = [x; u][gp_inputs], targets Δx = x_next − x.

Beside each GP, the affine least-squares baseline Δx ≈ W s + b on the same points and layout
(``model.affine_ridge``), so every experiment can say what a line already does.
"""

from __future__ import annotations

import numpy as np

from pipeline.config import lengthscale_bounds
from pipeline.gp.fit import FitSettings
from pipeline.gp.training import fit_record
from pipeline.linear_model import fit_affine
from pipeline.records import AffineModel
from stages import factories


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    system, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    for name in cfg.system.datasets:
        ds = factories.dataset_config(cfg, name)
        src = catalog.clustered(name)
        data = factories.read_transitions(cfg, src)
        x, u, x_next = data.x, data.u, data.x_next
        settings = FitSettings(restarts=cfg.model.restarts, max_iter=cfg.model.max_iter,
                               noise_floor=cfg.model.noise_floor, noise_init=cfg.model.noise_init,
                               period=cfg.model.periodic_period, seed=cfg.seed,
                               workers=cfg.model.workers, mean=str(cfg.model.mean),
                               lengthscale_bounds=lengthscale_bounds(cfg.model))
        record = fit_record(x, u, x_next, system, list(ds.gp_inputs), factories.plain(ds.gp_outputs), ds.period,
                            settings, name)
        s, y, meta = record.s, record.y, record.meta
        out = catalog.gp_model(name)
        record.write(out, config={"model": factories.plain(cfg.model), "seed": cfg.seed,
                                  "gp_inputs": list(ds.gp_inputs), "gp_outputs": factories.plain(ds.gp_outputs)},
                     inputs=[src])
        print(f"fit: {name}: {len(s)} points, -mll/pt {np.round(meta['neg_mll_per_point'], 3).tolist()} -> {out}")
        layout = {k: meta[k] for k in ("gp_inputs", "input_index", "output_index", "kinematics", "state_names",
                                       "input_names", "angle_states", "period", "dataset")}
        affine = fit_affine(s, y, cfg.model.affine_ridge)
        out = catalog.affine_model(name)
        AffineModel(s, y, {**layout, "fit": affine.to_dict(), "ridge": cfg.model.affine_ridge}).write(
            out, config={"affine_ridge": cfg.model.affine_ridge, "gp_inputs": list(ds.gp_inputs),
                         "gp_outputs": factories.plain(ds.gp_outputs)}, inputs=[src])
        print(f"fit: {name}: affine least squares (ridge {cfg.model.affine_ridge:g}) -> {out}")
