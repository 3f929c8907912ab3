"""Config → objects: the system's coordinates and model, its plant, tasks, models and controllers.

Everything a stage builds from the composed config is built here, once. Paths come from the
catalog (pipeline/catalog.py); artifacts are read and written as records (pipeline/records.py).
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline import artifacts
from pipeline.catalog import Catalog
from pipeline.closed_loop import Rollout, run_closed_loop
from pipeline.config import (ANALYTIC_PLANT, GP_MODEL_NAMES, LEARNED_MODELS, SELECT_CANDIDATES, TaskKind,
                             lengthscale_bounds, lengthscale_prior, tightened_base)
from pipeline.dynamics import SystemDynamics
from pipeline.errors import ArtifactError, ConfigError, PipelineError
from pipeline.gp.fit import FitSettings
from pipeline.mpc.controller import LTVMPC, MPCSettings, settings_from_config
from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.base import Plant
from pipeline.plugins import locate
from pipeline.records import AffineModel, GPModel, Transitions
from pipeline.sampling import exploration_noise
from pipeline.systems import ControlSystem, Coordinates, system_coordinates
from pipeline.tasks import GoalSequence, HoldTask, Task
from pipeline.uncertainty import increment_variance


def plain(node) -> object:
    """A resolved plain-Python copy of a config node (hashable into provenance)."""
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def catalog(cfg: DictConfig) -> Catalog:
    return Catalog.of(cfg)


def _resolve(cfg: DictConfig) -> tuple[Coordinates, ControlSystem | None]:
    sc = cfg.system
    return system_coordinates(sc.model, plain(sc.params), plain(sc.states), plain(sc.inputs), plain(sc.angle_states))


def coordinates(cfg: DictConfig) -> Coordinates:
    """The system's state, input and angle names (the model's, or ``system.states`` / ``inputs``)."""
    return _resolve(cfg)[0]


def system_model(cfg: DictConfig, needed_by: str = "this stage") -> ControlSystem:
    """The analytic model ``system.model``; an error when the system has none."""
    model = _resolve(cfg)[1]
    if model is None:
        raise ConfigError(f"system '{cfg.system.name}' has no analytic model (system.model is null): "
                          f"{needed_by} needs one")
    return model


def make_plant(cfg: DictConfig, plant_args: dict | None = None) -> Plant:
    """The simulator ``system.plant`` built with physics_dt, params and ``system.plant_args``
    (``plant_args`` replaces some of those), read through ``system.sensor_noise_std`` if set."""
    sc = cfg.system
    if sc.plant is None:
        raise ConfigError(f"system '{sc.name}' has no plant (system.plant is null): this stage simulates; "
                          "a robot known from its logs alone can be fitted and evaluated offline")
    if sc.plant == ANALYTIC_PLANT:
        plant = AnalyticPlant(system_model(cfg, "plant: analytic"), sc.physics_dt)
    else:
        cls = locate(sc.plant, "system.plant", Plant)
        args = {**plain(sc.params), **plain(sc.plant_args), **(plant_args or {})}
        key = "system.robustness.plant_args" if plant_args else "system.plant_args"
        try:
            inspect.signature(cls).bind(physics_dt=sc.physics_dt, **args)
        except TypeError as exc:
            raise ConfigError(f"{key}: {sc.plant} does not take physics_dt and {sorted(args)} as keywords "
                              f"(system.params and plant_args): {exc}") from None
        try:
            plant = cls(physics_dt=sc.physics_dt, **args)
        except ValueError as exc:
            raise ConfigError(f"{key}: {sc.plant} rejected its arguments: {exc}") from None
    if sc.sensor_noise_std:
        from pipeline.plants.twin import NoisySensor
        from pipeline.sampling import dataset_rng

        return NoisySensor(plant, np.asarray(sc.sensor_noise_std, dtype=np.float64),
                           dataset_rng(cfg.seed, "sensor_noise"))
    return plant


def dataset_config(cfg: DictConfig, name: str) -> DictConfig:
    if name not in cfg.system.datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset '{name}' "
                          f"(has: {', '.join(cfg.system.datasets)})")
    return cfg.system.datasets[name]


def read_transitions(cfg: DictConfig, path: Path) -> Transitions:
    """A Transitions record of this system's layout (names and widths checked)."""
    return Transitions.read(path, coordinates(cfg), f"system '{cfg.system.name}'")


def read_gp_model(cfg: DictConfig, path: Path) -> GPModel:
    """A GPModel record fitted for this system (names checked)."""
    return GPModel.read(path, coordinates(cfg), f"system '{cfg.system.name}'")


def true_model_substeps(cfg: DictConfig) -> int:
    """RK4 substeps per hold period of the analytic model (closed_loop.true_model_substeps; 5 without a task)."""
    return int(cfg.system.closed_loop.true_model_substeps) if cfg.system.closed_loop is not None else 5


def analytic_dynamics(cfg: DictConfig, period: float) -> SystemDynamics:
    """The analytic ("true" / "nominal") model's RK4 map over one hold period."""
    return SystemDynamics(system_model(cfg, "the true / nominal model"), period, true_model_substeps(cfg))


ANALYTIC_NAMES = ("true", "nominal")  # the analytic model, by the name each paper figure uses


def base_model(name: str) -> str:
    """The model a controller name runs on: ``gp_tight`` (uncertainty-aware) runs on ``gp``."""
    return tightened_base(name) or name


def is_tightened(name: str) -> bool:
    """Whether ``name`` is an uncertainty-aware controller (``<gp model>_tight``)."""
    return tightened_base(name) is not None


def dynamics_for(cfg: DictConfig, name: str, dataset: str, period: float, key: str):
    """The MPC model called ``name``: the GP (prior mean model.mean), the affine-mean GP, the GP
    of the analytic model's residual or the affine least-squares model fitted on ``dataset``, or
    the analytic model (a ``_tight`` name: its base model's). ``key`` names the
    config list the name came from."""
    name = base_model(name)
    if name in GP_MODEL_NAMES:  # a GPModel record (model_inputs names its file)
        return read_gp_model(cfg, model_inputs(cfg, name, dataset)[0]).dynamics()
    if name == "affine":
        return AffineModel.read(catalog(cfg).affine_model(dataset), coordinates(cfg),
                                f"system '{cfg.system.name}'").dynamics()
    if name in ANALYTIC_NAMES:
        return analytic_dynamics(cfg, period)
    raise ConfigError(f"{key}: unknown model '{name}' (gp | gp_affine | gp_select | gp_residual | gp_sparse | affine | "
                      f"{' | '.join(ANALYTIC_NAMES)})")


ALL_ROWS_MODELS = ("gp_sparse",)  # fitted on every transition: no row is held out from them


def fitted_models(cfg: DictConfig, dataset: str) -> list[str]:
    """The models stage=fit writes for ``dataset`` under this config, in LEARNED_MODELS order: gp,
    gp_affine (model.affine_mean_gp), gp_select (model.gp_select with gp_affine), affine,
    gp_sparse (the dataset's sparse_gp), gp_residual (system.residual_gp)."""
    on = {"gp": True, "gp_affine": bool(cfg.model.affine_mean_gp),
          "gp_select": bool(cfg.model.affine_mean_gp and cfg.model.gp_select), "affine": True,
          "gp_sparse": bool(dataset_config(cfg, dataset).sparse_gp), "gp_residual": bool(cfg.system.residual_gp)}
    return [m for m in LEARNED_MODELS if on[m]]


def fitted_model_path(cfg: DictConfig, name: str, dataset: str) -> Path:
    """Where stage=fit writes learned model ``name`` (one of LEARNED_MODELS) of ``dataset``."""
    c = catalog(cfg)
    paths = {"gp": c.gp_model, "gp_affine": c.gp_affine_model, "gp_select": c.gp_select_model,
             "gp_residual": c.gp_residual_model, "gp_sparse": c.gp_sparse_model, "affine": c.affine_model}
    return paths[name](dataset)


def model_inputs(cfg: DictConfig, name: str, dataset: str) -> list[Path]:
    """The artifacts model ``name`` is read from (provenance of a closed loop)."""
    name = base_model(name)
    return [fitted_model_path(cfg, name, dataset)] if name in LEARNED_MODELS else []


def state_index(cfg: DictConfig, name: str, key: str) -> int:
    names = list(coordinates(cfg).state_names)
    if name not in names:
        raise ConfigError(f"{key}: '{name}' is not a state of system '{cfg.system.name}' ({', '.join(names)})")
    return names.index(name)


def make_task(cfg: DictConfig, cycle: bool = False, goals=None):
    """The closed-loop task of ``system.closed_loop`` (``cycle`` restarts a goal sequence;
    ``goals`` replaces its goals)."""
    task = cfg.system.closed_loop
    if task.kind == "hold":
        return HoldTask(task.target)
    if task.kind == "goals":
        goals = task.goals if goals is None else goals
        if not goals:
            raise ConfigError("closed_loop.kind=goals needs closed_loop.goals")
        position = tuple(state_index(cfg, n, "system.closed_loop.position") for n in task.position)
        pitch = state_index(cfg, task.pitch, "system.closed_loop.pitch") if task.pitch is not None else None
        return GoalSequence(plain(goals), task.goal_radius, task.target, position_index=position, pitch_index=pitch,
                            pitch_limit=task.fall_pitch_limit, cycle=cycle, lookahead=task.goal_lookahead)
    if cycle or goals is not None:
        raise ConfigError(f"system.closed_loop.kind: the task {task.kind} cannot drive data collection (cycled "
                          "goals): collect with kind: goals, or collect otherwise (method: uniform | logs)")
    return plugin_task(cfg)


def is_plugin_task(cfg: DictConfig) -> bool:
    """Whether ``system.closed_loop.kind`` names a task class of one's own (not hold | goals)."""
    return cfg.system.closed_loop.kind not in set(TaskKind)


def plugin_task(cfg: DictConfig) -> Task:
    """The :class:`pipeline.tasks.Task` subclass at ``system.closed_loop.kind``, built with
    ``target`` and ``task_args``; a ConfigError naming the key when it cannot be."""
    task = cfg.system.closed_loop
    cls = locate(task.kind, "system.closed_loop.kind", Task)
    missing = [m for m in ("reference", "outcome") if getattr(cls, m) is getattr(Task, m)]
    if missing:
        raise ConfigError(f"system.closed_loop.kind: {task.kind} does not implement {', '.join(missing)} "
                          "(pipeline.tasks.Task's interface)")
    args = {"target": list(task.target), **plain(task.task_args)}
    try:
        inspect.signature(cls).bind(**args)
    except TypeError as exc:
        raise ConfigError(f"system.closed_loop.task_args: {task.kind} does not take {sorted(args)} as keywords "
                          f"(target and task_args): {exc}") from None
    try:
        return cls(**args)
    except ValueError as exc:
        raise ConfigError(f"system.closed_loop.task_args: {task.kind} rejected its arguments: {exc}") from None


def fit_settings(cfg: DictConfig, mean: str, dataset: str) -> FitSettings:
    """The GP fit's settings for prior mean ``mean`` (its lengthscale band from model.lengthscale_bounds)."""
    m = cfg.model
    return FitSettings(restarts=m.restarts, max_iter=m.max_iter, noise_floor=m.noise_floor, noise_init=m.noise_init,
                       period=m.periodic_period, seed=cfg.seed, workers=m.workers, mean=mean, engine=str(m.engine),
                       lengthscale_bounds=lengthscale_bounds(m, mean), lengthscale_prior=lengthscale_prior(m, mean),
                       mean_prior_std=m.mean_prior_std,
                       affine_ridge=m.affine_ridge,
                       progress=f"fit {cfg.system.name}/{dataset}: {mean}-mean GP (output, restart)")


def mpc_settings(cfg: DictConfig, tightened: bool = False) -> MPCSettings:
    """The MPC settings (``tightened``: the uncertainty-aware variant's, mpc.tightened)."""
    return settings_from_config(plain(cfg.mpc), cfg.system.closed_loop.target, tightened)


def make_controller(cfg: DictConfig, dynamics, tightened: bool = False, variance=None) -> LTVMPC:
    return LTVMPC(dynamics, mpc_settings(cfg, tightened), coordinates(cfg).angle_indices, variance=variance)


def controller_for(cfg: DictConfig, name: str, dataset: str, period: float, key: str) -> LTVMPC:
    """The MPC of controller ``name`` (a model name of :func:`dynamics_for`); a ``_tight`` name's
    tightens mpc.tightened's state bounds by its GP's propagated uncertainty."""
    if not is_tightened(name):
        return make_controller(cfg, dynamics_for(cfg, name, dataset, period, key))
    (path,) = model_inputs(cfg, name, dataset)
    record = read_gp_model(cfg, path)
    return make_controller(cfg, record.dynamics(), tightened=True, variance=increment_variance(record))


def shared_closed_loops(cfg: DictConfig, names, dataset: str) -> dict[str, str]:
    """{name: the name whose closed loop it repeats} for the names of ``names`` that run exactly
    another's: ``gp_select`` (``gp_select_tight``) is a copy of the record of the model it chose,
    so where that model (its ``_tight``) is in ``names`` too, its closed loop is that one's, bit for bit
    (the controller reads nothing else of the record; tests/test_model_selection.py runs both)."""
    names = list(names)
    selecting = [name for name in names if base_model(name) == "gp_select"]
    if not selecting:
        return {}
    chosen = _gp_select_choice(cfg, dataset)
    same = {name: chosen + name.removeprefix("gp_select") for name in selecting}
    return {name: other for name, other in same.items() if other in names}


def _gp_select_choice(cfg: DictConfig, dataset: str) -> str:
    """The model gp_select's record names as chosen, checked to be a copy of that model's record."""
    path = catalog(cfg).gp_select_model(dataset)
    meta = artifacts.read_meta(path, artifacts.GP_MODEL)
    selection = meta.get("selection")
    if not isinstance(selection, dict) or selection.get("chosen") not in SELECT_CANDIDATES:
        raise ArtifactError(f"{path}: no gp_select choice in its meta (run stage=fit again)")
    (chosen_path,) = model_inputs(cfg, selection["chosen"], dataset)
    chosen = artifacts.read_meta(chosen_path, artifacts.GP_MODEL)
    if any(meta.get(k) != chosen.get(k) for k in ("hypers", "y_mean", "y_std", "gp_inputs", "mean")):
        raise ArtifactError(f"{path}: not a copy of {chosen_path}, the record it names as chosen "
                            "(a stale gp_select from an earlier fit): run stage=fit again")
    return selection["chosen"]


def record_nominal_mpc(cfg: DictConfig, plant: Plant, period: float, steps: int, task, exploration_std,
                       rng: np.random.Generator, stage: str, hint: str,
                       correlation_s: float | None = None) -> Rollout:
    """``steps`` of the nominal-model MPC on ``plant`` from ``closed_loop.x0``, doing ``task``, with
    exploration noise of std ``exploration_std`` added to every applied input, white or with
    correlation time ``correlation_s`` (:func:`pipeline.sampling.exploration_noise`); a fall, or a
    short run, is an error."""
    controller = make_controller(cfg, analytic_dynamics(cfg, period))
    noise = exploration_noise(exploration_std or [0.0] * controller.nu, correlation_s, period, rng)
    roll = run_closed_loop(plant, controller, np.asarray(cfg.system.closed_loop.x0, dtype=np.float64), period,
                           steps, task=task, input_noise=noise)
    if roll.fell or len(roll.t) < steps:
        raise PipelineError(f"{stage}: the nominal MPC fell after {len(roll.t)} of {steps} steps; {hint}")
    return roll


def pin_threads(n: int) -> None:
    """Fix torch's thread count: results then repeat bit for bit on one machine."""
    torch.set_num_threads(int(n))
