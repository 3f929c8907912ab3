"""collect: simulate the plant and write one ``transitions`` artifact per dataset."""

from __future__ import annotations

import numpy as np

from pipeline import artifacts
from pipeline.sampling import dataset_rng, sample_uniform_transitions
from stages import common


def run(cfg) -> None:
    system = common.system_model(cfg)
    with common.make_plant(cfg) as plant:
        for name in cfg.system.datasets:
            ds = common.dataset_config(cfg, name)
            x, u, x_next = sample_uniform_transitions(
                plant, ds.n, ds.period, ds.state_low, ds.state_high, ds.input_low, ds.input_high,
                dataset_rng(cfg.seed, name))
            frame = artifacts.transitions_frame(x, u, x_next, np.arange(ds.n))
            read = {"seed": cfg.seed, "system": {k: common.plain(cfg.system[k]) for k in
                                                 ("name", "model", "plant", "physics_dt", "params")},
                    "dataset": common.plain(ds)}
            meta = {"system": cfg.system.name, "dataset": name, "period": ds.period,
                    "state_names": list(system.state_names), "input_names": list(system.input_names),
                    "angle_states": list(system.angle_states), "plant": cfg.system.plant,
                    "source": "simulation"}
            artifacts.write_artifact(common.collected(cfg, name), frame, artifacts.TRANSITIONS,
                                     config=read, meta=meta)
            print(f"collect: {name}: {ds.n} transitions of {ds.period} s -> {common.collected(cfg, name)}")
