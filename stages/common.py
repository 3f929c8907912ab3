"""Glue shared by the stages: artifact paths (the catalog) and config → objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline import artifacts
from pipeline.closed_loop import Rollout, run_closed_loop
from pipeline.dynamics import GPDynamics, SystemDynamics
from pipeline.errors import ConfigError, PipelineError
from pipeline.gp.kernel import KernelHypers
from pipeline.gp.posterior import GPPosterior
from pipeline.mpc.controller import LTVMPC, MPCSettings
from pipeline.mpc.qp import QPSettings
from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.base import Plant
from pipeline.systems import ControlSystem, make_system
from pipeline.tasks import GoalSequence, HoldTask


# --- catalog: where every artifact lives -----------------------------------------------------
def stage_dir(cfg: DictConfig, stage: str) -> Path:
    return Path(cfg.paths.data) / cfg.system.name / stage


def collected(cfg: DictConfig, dataset: str, *, reading: bool = False) -> Path:
    """The collect artifact; a reader honours ``paths.collect_from`` (a shared dataset)."""
    if reading and cfg.paths.collect_from:
        return Path(cfg.paths.collect_from) / cfg.system.name / "collect" / f"{dataset}.parquet"
    return stage_dir(cfg, "collect") / f"{dataset}.parquet"


def clustered(cfg: DictConfig, dataset: str) -> Path:
    return stage_dir(cfg, "cluster") / f"{dataset}.parquet"


def fitted(cfg: DictConfig, dataset: str) -> Path:
    return stage_dir(cfg, "fit") / f"{dataset}.parquet"


def derived(cfg: DictConfig, name: str) -> Path:
    return stage_dir(cfg, "derive") / f"{name}.parquet"


def evaluated(cfg: DictConfig, model: str) -> Path:
    return stage_dir(cfg, "evaluate") / f"{model}.parquet"


def timing(cfg: DictConfig, model: str) -> Path:
    """Sidecar with wall-clock step times: kept apart so the rollout's bytes stay repeatable."""
    return stage_dir(cfg, "evaluate_timing") / f"{model}.parquet"


def logs_dir(cfg: DictConfig) -> Path:
    """Where ``stage=twin_logs`` writes the logs it records."""
    return Path(cfg.paths.data) / cfg.system.name / "logs"


def report_dir(cfg: DictConfig) -> Path:
    return Path(cfg.paths.reports) / cfg.system.name


# --- config → objects ------------------------------------------------------------------------
def plain(node) -> object:
    """A resolved plain-Python copy of a config node (hashable into provenance)."""
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def system_model(cfg: DictConfig) -> ControlSystem:
    return make_system(cfg.system.model, plain(cfg.system.params))


def make_plant(cfg: DictConfig, payload: dict | None = None) -> Plant:
    """The simulator named by ``system.plant`` (``payload`` replaces the twin's payload keys)."""
    kind, params = cfg.system.plant, plain(cfg.system.params)
    if kind == "analytic":
        return AnalyticPlant(system_model(cfg), cfg.system.physics_dt)
    if kind == "pybullet" and cfg.system.model == "pendulum":
        from pipeline.plants.pybullet_pendulum import PyBulletPendulum

        return PyBulletPendulum(physics_dt=cfg.system.physics_dt, **params)
    if kind == "pybullet" and cfg.system.model == "segway":
        from pipeline.plants.pybullet_segway import PyBulletSegway

        twin = cfg.system.twin
        if twin is None:
            return PyBulletSegway(physics_dt=cfg.system.physics_dt, **params)
        load = {"payload_mass": twin.payload_mass, "payload_offset": tuple(twin.payload_offset),
                "payload_swing": twin.payload_swing, "payload_arm": twin.payload_arm, **(payload or {})}
        plant = PyBulletSegway(physics_dt=cfg.system.physics_dt, **params, **load,
                               actuation_delay=twin.actuation_delay)
        if twin.noise_std:
            from pipeline.plants.twin import NoisySensor
            from pipeline.sampling import dataset_rng

            return NoisySensor(plant, np.asarray(twin.noise_std, dtype=np.float64),
                               dataset_rng(cfg.seed, "sensor_noise"))
        return plant
    raise ConfigError(f"system '{cfg.system.name}': no plant '{kind}' for model '{cfg.system.model}'")


def dataset_config(cfg: DictConfig, name: str) -> DictConfig:
    if name not in cfg.system.datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset '{name}' "
                          f"(has: {', '.join(cfg.system.datasets)})")
    return cfg.system.datasets[name]


def output_layout(system: ControlSystem, names) -> tuple[list[int], tuple[int, int, int, int] | None]:
    """State indices the GP learns (``names``; None = all) and the planar-kinematics indices
    (X, Y, θ, v) when X and Y are left out."""
    if names is None:
        return list(range(system.nx)), None
    states = list(system.state_names)
    unknown = [n for n in names if n not in states]
    if unknown:
        raise ConfigError(f"gp_outputs {unknown} are not states of this system ({states})")
    left_out = sorted(set(states) - set(names))
    if not left_out:
        return [states.index(n) for n in names], None
    planar = ("X", "Y", "theta", "v")
    if left_out != ["X", "Y"] or not all(n in states for n in planar) or not {"theta", "v"} <= set(names):
        raise ConfigError(f"gp_outputs leave out {left_out}: only X, Y may be left out (propagated "
                          "kinematically from the learned theta and v)")
    return [states.index(n) for n in names], tuple(states.index(n) for n in planar)


def input_index(system: ControlSystem, names) -> list[int]:
    """Positions in [x; u] of the named GP input coordinates."""
    coords = list(system.state_names) + list(system.input_names)
    unknown = [n for n in names if n not in coords]
    if unknown:
        raise ConfigError(f"gp_inputs {unknown} are not coordinates of this system ({coords})")
    return [coords.index(n) for n in names]


def read_transitions(cfg: DictConfig, path: Path) -> artifacts.Artifact:
    """A ``transitions`` artifact of this system's layout: x and x_next of width nx, u of nu."""
    system = system_model(cfg)
    art = artifacts.read_artifact(path, artifacts.TRANSITIONS)
    _same_names(art, system, cfg.system.name)
    return artifacts.check_widths(art, {"x": system.nx, "u": system.nu, "x_next": system.nx},
                                  f"system '{cfg.system.name}' ({', '.join(system.state_names)} | "
                                  f"{', '.join(system.input_names)})")


def _same_names(art: artifacts.Artifact, system: ControlSystem, name: str) -> None:
    """The artifact's recorded state and input names (if any) are the system's."""
    for key, names in (("state_names", system.state_names), ("input_names", system.input_names)):
        found = art.meta.get(key)
        if found is not None and list(found) != list(names):
            raise artifacts.ArtifactError(f"{art.path}: {key} {list(found)} are not those of system "
                                          f"'{name}' ({list(names)}): an artifact of another system")


def posterior_from(s: np.ndarray, y: np.ndarray, meta: dict) -> GPPosterior:
    """The posterior on inputs s, targets y with the hyperparameters of a ``gp_model`` meta."""
    return GPPosterior(s, y, KernelHypers.from_dict(meta["hypers"]), np.array(meta["y_mean"]),
                       np.array(meta["y_std"]))


def load_gp_dynamics(path: Path, cfg: DictConfig | None = None) -> GPDynamics:
    """Rebuild the posterior exactly from a ``gp_model`` artifact (of ``cfg``'s system, if given)."""
    art = artifacts.read_artifact(path, artifacts.GP_MODEL)
    meta = art.meta
    if cfg is not None:
        _same_names(art, system_model(cfg), cfg.system.name)
    artifacts.check_widths(art, {"s": len(meta["input_index"]), "y": len(meta["output_index"])},
                           "its own meta (input_index, output_index)")
    posterior = posterior_from(artifacts.to_numpy(art.frame, "s"), artifacts.to_numpy(art.frame, "y"), meta)
    kinematics = tuple(meta["kinematics"]) if meta.get("kinematics") is not None else None
    return GPDynamics(posterior, meta["input_index"], len(meta["state_names"]), len(meta["input_names"]),
                      meta["period"], output_index=meta.get("output_index"), kinematics=kinematics)


def analytic_dynamics(cfg: DictConfig, period: float) -> SystemDynamics:
    """The analytic ("true" / "nominal") model's RK4 map over one hold period."""
    return SystemDynamics(system_model(cfg), period, cfg.system.closed_loop.true_model_substeps)


ANALYTIC_NAMES = ("true", "nominal")  # the analytic model, by the name each paper figure uses


def dynamics_for(cfg: DictConfig, name: str, model_path: Path, period: float, key: str):
    """The MPC model called ``name``: the GP of ``model_path``, or the analytic model.

    ``key`` names the config list the name came from, for the error message.
    """
    if name == "gp":
        return load_gp_dynamics(model_path, cfg)
    if name in ANALYTIC_NAMES:
        return analytic_dynamics(cfg, period)
    raise ConfigError(f"{key}: unknown model '{name}' (gp | {' | '.join(ANALYTIC_NAMES)})")


def make_task(cfg: DictConfig, cycle: bool = False, goals=None):
    """The closed-loop task of ``system.closed_loop`` (``cycle`` restarts a goal sequence;
    ``goals`` replaces its goals)."""
    task = cfg.system.closed_loop
    if task.kind == "hold":
        return HoldTask(task.target)
    if task.kind == "goals":
        system = system_model(cfg)
        goals = task.goals if goals is None else goals
        if not goals:
            raise ConfigError("closed_loop.kind=goals needs closed_loop.goals")
        names = list(system.state_names)
        pitch = names.index("psi") if "psi" in names else None
        return GoalSequence(plain(goals), task.goal_radius, task.target,
                            position_index=(names.index("X"), names.index("Y")), pitch_index=pitch,
                            pitch_limit=task.fall_pitch_limit, cycle=cycle, lookahead=task.goal_lookahead)
    raise ConfigError(f"closed_loop.kind: unknown task '{task.kind}' (hold | goals)")


def make_controller(cfg: DictConfig, dynamics) -> LTVMPC:
    return LTVMPC(dynamics, mpc_settings(cfg), system_model(cfg).angle_indices)


def record_nominal_mpc(cfg: DictConfig, plant: Plant, period: float, steps: int, task, exploration_std,
                       rng: np.random.Generator, stage: str, hint: str) -> Rollout:
    """``steps`` of the nominal-model MPC on ``plant`` from ``closed_loop.x0``, doing ``task``, with
    N(0, diag(exploration_std²)) added to every applied input; a fall, or a short run, is an error."""
    controller = make_controller(cfg, analytic_dynamics(cfg, period))
    std = np.asarray(exploration_std or [0.0] * controller.nu, dtype=np.float64)
    noise = (lambda: rng.normal(0.0, std)) if np.any(std > 0) else None
    roll = run_closed_loop(plant, controller, np.asarray(cfg.system.closed_loop.x0, dtype=np.float64), period,
                           steps, task=task, input_noise=noise)
    if roll.fell or len(roll.t) < steps:
        raise PipelineError(f"{stage}: the nominal MPC fell after {len(roll.t)} of {steps} steps; {hint}")
    return roll


def mpc_settings(cfg: DictConfig) -> MPCSettings:
    m = plain(cfg.mpc)
    qp = QPSettings(**m.pop("qp"))
    return MPCSettings(x_ref=list(cfg.system.closed_loop.target), qp=qp, **m)


def pin_threads(n: int) -> None:
    """Fix torch's thread count: results then repeat bit for bit on one machine."""
    torch.set_num_threads(int(n))
