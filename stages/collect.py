"""collect: simulate the plant and write one ``transitions`` artifact per dataset."""

from __future__ import annotations

import numpy as np

from pipeline import artifacts
from pipeline.errors import ConfigError
from pipeline.sampling import dataset_rng, sample_uniform_transitions
from stages import common


def _uniform(cfg, ds, plant, rng):
    for key in ("state_low", "state_high", "input_low", "input_high"):
        if ds[key] is None:
            raise ConfigError(f"dataset method 'uniform' needs {key}")
    return sample_uniform_transitions(plant, ds.n, ds.period, ds.state_low, ds.state_high, ds.input_low,
                                      ds.input_high, rng)


def _mpc_task(cfg, ds, plant, rng):
    """The nominal-model MPC doing the closed-loop task (goals cycled), input noise added."""
    roll = common.record_nominal_mpc(cfg, plant, ds.period, ds.n, common.make_task(cfg, cycle=True),
                                     ds.exploration_std, rng, "collect", "lower exploration_std or retune mpc")
    print(f"collect: nominal MPC reached {roll.goals_total_reached} goals while collecting")
    return roll.x, roll.u, roll.x_next


METHODS = {"uniform": _uniform, "mpc_task": _mpc_task}


def run(cfg) -> None:
    system = common.system_model(cfg)
    with common.make_plant(cfg) as plant:
        for name in cfg.system.datasets:
            ds = common.dataset_config(cfg, name)
            if ds.method == "logs":
                continue  # filled by stage=ingest
            if ds.method not in METHODS:
                raise ConfigError(f"dataset '{name}': unknown method '{ds.method}' ({' | '.join(METHODS)})")
            x, u, x_next = METHODS[ds.method](cfg, ds, plant, dataset_rng(cfg.seed, name))
            frame = artifacts.transitions_frame(x, u, x_next, np.arange(len(x)))
            read = {"seed": cfg.seed, "system": {k: common.plain(cfg.system[k]) for k in
                                                 ("name", "model", "plant", "physics_dt", "params")},
                    "dataset": common.plain(ds)}
            if ds.method == "mpc_task":
                read.update(task=common.plain(cfg.system.closed_loop), mpc=common.plain(cfg.mpc))
            meta = {"system": cfg.system.name, "dataset": name, "period": ds.period, "method": ds.method,
                    "state_names": list(system.state_names), "input_names": list(system.input_names),
                    "angle_states": list(system.angle_states), "plant": cfg.system.plant,
                    "source": "simulation"}
            artifacts.write_artifact(common.collected(cfg, name), frame, artifacts.TRANSITIONS,
                                     config=read, meta=meta)
            print(f"collect: {name}: {len(x)} transitions of {ds.period} s -> {common.collected(cfg, name)}")
