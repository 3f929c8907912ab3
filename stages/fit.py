"""fit: one exact GP per state dimension on s = [x; u][gp_inputs], targets Δx = x_next − x."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.gp.fit import FitSettings, fit_gps
from stages import common


def run(cfg) -> None:
    common.pin_threads(cfg.model.threads)
    system = common.system_model(cfg)
    for name in cfg.system.datasets:
        ds = common.dataset_config(cfg, name)
        src = common.clustered(cfg, name)
        art = common.read_transitions(cfg, src)
        x, u, x_next = (artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next"))
        index = common.input_index(system, ds.gp_inputs)
        outputs, kinematics = common.output_layout(system, ds.gp_outputs)
        s = np.concatenate([x, u], axis=1)[:, index]
        y = (x_next - x)[:, outputs]
        periodic = [i for i, n in enumerate(ds.gp_inputs) if n in system.angle_states]
        rbf = [i for i, n in enumerate(ds.gp_inputs) if n not in system.angle_states]
        settings = FitSettings(restarts=cfg.model.restarts, max_iter=cfg.model.max_iter,
                               noise_floor=cfg.model.noise_floor, noise_init=cfg.model.noise_init,
                               period=cfg.model.periodic_period, seed=cfg.seed,
                               workers=cfg.model.workers)
        hypers, y_mean, y_std, losses = fit_gps(s, y, periodic, rbf, settings)
        frame = pl.DataFrame({"s": artifacts.array_column(s), "y": artifacts.array_column(y)})
        meta = {"hypers": hypers.to_dict(), "y_mean": y_mean.tolist(), "y_std": y_std.tolist(),
                "neg_mll_per_point": losses, "gp_inputs": list(ds.gp_inputs), "input_index": index,
                "output_index": outputs, "kinematics": kinematics,
                "state_names": list(system.state_names), "input_names": list(system.input_names),
                "period": ds.period, "dataset": name}
        artifacts.write_artifact(common.fitted(cfg, name), frame, artifacts.GP_MODEL,
                                 config={"model": common.plain(cfg.model), "seed": cfg.seed,
                                         "gp_inputs": list(ds.gp_inputs),
                                         "gp_outputs": common.plain(ds.gp_outputs)},
                                 inputs=[src], meta=meta)
        print(f"fit: {name}: {len(s)} points, -mll/pt {np.round(losses, 3).tolist()} -> {common.fitted(cfg, name)}")
