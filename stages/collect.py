"""collect: simulate the plant and write one ``transitions`` artifact per dataset."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from pipeline.config import SampleDesign
from pipeline.errors import ConfigError
from pipeline.gp.training import fit_record
from pipeline.progress import progress_bar
from pipeline.records import Transitions
from pipeline.sampling import dataset_rng, sample_uniform_transitions
from pipeline.variance_design import Box, imagined_plans, sample_by_variance
from stages import factories

log = logging.getLogger(__name__)


def _uniform(cfg, name, ds, plant, rng):
    """(x, u, x_next, meta of the design) of the box's design."""
    for key in ("state_low", "state_high", "input_low", "input_high"):
        if ds[key] is None:
            raise ConfigError(f"dataset method 'uniform' needs {key}")
    if ds.design == SampleDesign.variance:
        return _by_variance(cfg, name, ds, plant, rng)
    return (*sample_uniform_transitions(plant, ds.n, ds.period, ds.state_low, ds.state_high, ds.input_low,
                                        ds.input_high, rng, str(ds.design)), {})


def _by_variance(cfg, name, ds, plant, rng):
    """Design ``variance`` (pipeline/variance_design.py): the task's GP-MPC (model.mean's GP) in its
    own mean model from closed_loop.x0, for variance_rollout_s (default: the task's duration)."""
    coords, task = factories.coordinates(cfg), cfg.system.closed_loop
    box = Box(*(np.asarray(ds[k], dtype=np.float64) for k in ("state_low", "state_high", "input_low", "input_high")),
              angles=tuple(coords.angle_indices))
    settings = replace(factories.fit_settings(cfg, str(cfg.model.mean), name), progress=None)
    seconds = ds.variance_rollout_s if ds.variance_rollout_s is not None else task.duration_s
    steps = max(1, round(seconds / ds.period))

    def fit(x, u, x_next):
        return fit_record(x, u, x_next, coords, list(ds.gp_inputs), factories.plain(ds.gp_outputs), ds.period,
                          settings, name)

    def plans(record):
        dynamics = record.dynamics()
        return imagined_plans(factories.make_controller(cfg, dynamics), dynamics,
                              np.asarray(task.x0, dtype=np.float64), steps)

    with progress_bar(ds.n - ds.variance_initial, f"collect {cfg.system.name}/{name}: variance design") as bar:
        x, u, x_next, sources = sample_by_variance(plant, ds.n, ds.period, box, ds.variance_initial, rng, fit, plans,
                                                   progress=lambda _: bar.update(1))
    chosen = [s for s in sources if s != "uniform"]
    log.info(f"collect: {name}: variance design, {ds.variance_initial} uniform draws then {len(chosen)} chosen "
             f"along {steps}-step imagined closed loops (relative variance at the choice: "
             f"{np.round(chosen, 3).tolist()})")
    design = {"variance_initial": int(ds.variance_initial), "variance_rollout_steps": steps, "variance_sources": sources}
    return x, u, x_next, design


def _mpc_task(cfg, name, ds, plant, rng):
    """The nominal-model MPC doing the closed-loop task (goals cycled), input noise added (white, or
    correlated over ``exploration_correlation_s``)."""
    roll = factories.record_nominal_mpc(cfg, plant, ds.period, ds.n, factories.make_task(cfg, cycle=True),
                                        ds.exploration_std, rng, "collect", "lower exploration_std or retune mpc",
                                        correlation_s=ds.exploration_correlation_s)
    log.info(f"collect: nominal MPC reached {roll.goals_total_reached} goals while collecting")
    return roll.x, roll.u, roll.x_next, {"exploration_std": factories.plain(ds.exploration_std),
                                         "exploration_correlation_s": ds.exploration_correlation_s}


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
            x, u, x_next, how_meta = METHODS[ds.method](cfg, name, ds, plant, dataset_rng(cfg.seed, name))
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
            meta.update(how_meta)
            out = catalog.transitions(name)
            Transitions(x, u, x_next, np.arange(len(x)), meta).write(out, config=read)
            log.info(f"collect: {name}: {len(x)} transitions of {ds.period} s{how} -> {out}")
