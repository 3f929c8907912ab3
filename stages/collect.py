"""collect: simulate the plant and write one ``transitions`` artifact per dataset."""

from __future__ import annotations

import logging

import numpy as np

from pipeline.errors import ConfigError
from pipeline.records import Transitions
from pipeline.sampling import dataset_rng, sample_uniform_transitions
from stages import factories

log = logging.getLogger(__name__)


def _uniform(cfg, ds, plant, rng):
    for key in ("state_low", "state_high", "input_low", "input_high"):
        if ds[key] is None:
            raise ConfigError(f"dataset method 'uniform' needs {key}")
    return sample_uniform_transitions(plant, ds.n, ds.period, ds.state_low, ds.state_high, ds.input_low,
                                      ds.input_high, rng, str(ds.design))


def _mpc_task(cfg, ds, plant, rng):
    """The nominal-model MPC doing the closed-loop task (goals cycled), input noise added."""
    roll = factories.record_nominal_mpc(cfg, plant, ds.period, ds.n, factories.make_task(cfg, cycle=True),
                                     ds.exploration_std, rng, "collect", "lower exploration_std or retune mpc")
    log.info(f"collect: nominal MPC reached {roll.goals_total_reached} goals while collecting")
    return roll.x, roll.u, roll.x_next


METHODS = {"uniform": _uniform, "mpc_task": _mpc_task}


def run(cfg) -> None:
    coords, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    with factories.make_plant(cfg) as plant:
        for name in cfg.system.datasets:
            ds = factories.dataset_config(cfg, name)
            if ds.method == "logs":
                continue  # filled by stage=ingest
            if ds.method not in METHODS:
                raise ConfigError(f"dataset '{name}': unknown method '{ds.method}' ({' | '.join(METHODS)})")
            x, u, x_next = METHODS[ds.method](cfg, ds, plant, dataset_rng(cfg.seed, name))
            read = {"seed": cfg.seed, "system": {k: factories.plain(cfg.system[k]) for k in
                                                 ("name", "model", "plant", "plant_args", "sensor_noise_std",
                                                  "physics_dt", "params")},
                    "dataset": factories.plain(ds)}
            if ds.method == "mpc_task":
                read.update(task=factories.plain(cfg.system.closed_loop), mpc=factories.plain(cfg.mpc))
            meta = {"system": cfg.system.name, "dataset": name, "period": ds.period, "method": ds.method,
                    "state_names": list(coords.state_names), "input_names": list(coords.input_names),
                    "angle_states": list(coords.angle_states), "plant": cfg.system.plant,
                    "source": "simulation"}
            how = ""
            if ds.method == "uniform":
                meta["design"] = str(ds.design)
                how = f", {ds.design} design"
            out = catalog.transitions(name)
            Transitions(x, u, x_next, np.arange(len(x)), meta).write(out, config=read)
            log.info(f"collect: {name}: {len(x)} transitions of {ds.period} s{how} -> {out}")
