"""Glue shared by the stages: artifact paths (the catalog) and config → objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline import artifacts
from pipeline.dynamics import GPDynamics, SystemDynamics
from pipeline.errors import ConfigError
from pipeline.gp.kernel import KernelHypers
from pipeline.gp.posterior import GPPosterior
from pipeline.mpc.controller import MPCSettings
from pipeline.mpc.qp import QPSettings
from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.base import Plant
from pipeline.systems import ControlSystem, make_system


# --- catalog: where every artifact lives -----------------------------------------------------
def stage_dir(cfg: DictConfig, stage: str) -> Path:
    return Path(cfg.paths.data) / cfg.system.name / stage


def collected(cfg: DictConfig, dataset: str) -> Path:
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


def report_dir(cfg: DictConfig) -> Path:
    return Path(cfg.paths.reports) / cfg.system.name


# --- config → objects ------------------------------------------------------------------------
def plain(node) -> object:
    """A resolved plain-Python copy of a config node (hashable into provenance)."""
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def system_model(cfg: DictConfig) -> ControlSystem:
    return make_system(cfg.system.model, plain(cfg.system.params))


def make_plant(cfg: DictConfig) -> Plant:
    """The simulator named by ``system.plant``."""
    kind, params = cfg.system.plant, plain(cfg.system.params)
    if kind == "analytic":
        return AnalyticPlant(system_model(cfg), cfg.system.physics_dt)
    if kind == "pybullet" and cfg.system.model == "pendulum":
        from pipeline.plants.pybullet_pendulum import PyBulletPendulum

        return PyBulletPendulum(physics_dt=cfg.system.physics_dt, **params)
    raise ConfigError(f"system '{cfg.system.name}': no plant '{kind}' for model '{cfg.system.model}'")


def dataset_config(cfg: DictConfig, name: str) -> DictConfig:
    if name not in cfg.system.datasets:
        raise ConfigError(f"system '{cfg.system.name}' has no dataset '{name}' "
                          f"(has: {', '.join(cfg.system.datasets)})")
    return cfg.system.datasets[name]


def input_index(system: ControlSystem, names) -> list[int]:
    """Positions in [x; u] of the named GP input coordinates."""
    coords = list(system.state_names) + list(system.input_names)
    unknown = [n for n in names if n not in coords]
    if unknown:
        raise ConfigError(f"gp_inputs {unknown} are not coordinates of this system ({coords})")
    return [coords.index(n) for n in names]


def load_gp_dynamics(path: Path) -> GPDynamics:
    """Rebuild the posterior exactly from a ``gp_model`` artifact."""
    art = artifacts.read_artifact(path, artifacts.GP_MODEL)
    meta = art.meta
    posterior = GPPosterior(artifacts.to_numpy(art.frame, "s"), artifacts.to_numpy(art.frame, "y"),
                            KernelHypers.from_dict(meta["hypers"]), np.array(meta["y_mean"]),
                            np.array(meta["y_std"]))
    return GPDynamics(posterior, meta["input_index"], len(meta["state_names"]), len(meta["input_names"]),
                      meta["period"])


def true_dynamics(cfg: DictConfig, period: float) -> SystemDynamics:
    return SystemDynamics(system_model(cfg), period, cfg.system.closed_loop.true_model_substeps)


def mpc_settings(cfg: DictConfig) -> MPCSettings:
    m = plain(cfg.mpc)
    qp = QPSettings(**m.pop("qp"))
    return MPCSettings(x_ref=list(cfg.system.closed_loop.target), qp=qp, **m)


def pin_threads(n: int) -> None:
    """Fix torch's thread count: results then repeat bit for bit on one machine."""
    torch.set_num_threads(int(n))
