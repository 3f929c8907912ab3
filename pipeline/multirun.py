"""Multirun jobs keep apart: each writes under its own data folder unless the config gives one.

``python -m pipeline -m stage=all seed=0,1 paths.data=runs/s`` would otherwise send both jobs to
``runs/s`` (the second overwriting the first's artifacts, the first's report reading the second's
fit). In a multirun job whose ``paths.data`` is a plain path (no ``${...}`` naming a swept key,
as ``conf/experiment/*.yaml`` use), the job's data root becomes ``<paths.data>/<key=value,...>``
of the keys the sweep varies (``seed=0,1`` on the command line or ``hydra.sweeper.params``), read
from the sweep's ``multirun.yaml``: ``runs/s/seed=0``.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

SWEEP_SYNTAX = (",", "range(", "choice(", "glob(", "interval(")


def swept_keys(sweep_overrides: list[str], sweeper_params: dict) -> set[str]:
    """Keys a multirun varies: command-line overrides in sweep syntax, and the sweeper's params."""
    keys = set(sweeper_params)
    for override in sweep_overrides:
        key, _, value = override.lstrip("+~").partition("=")
        if any(token in value for token in SWEEP_SYNTAX):
            keys.add(key)
    return keys


def job_folder(job_overrides: list[str], swept: set[str]) -> str:
    """``key=value`` of the job's swept keys, sorted, joined by commas (Hydra's override_dirname
    convention); '/' in a value becomes '_'."""
    kept = sorted(o.lstrip("+~") for o in job_overrides if o.lstrip("+~").partition("=")[0] in swept)
    return ",".join(o.replace("/", "_") for o in kept)


def separate_job_data(cfg: DictConfig) -> str | None:
    """In a multirun job, point ``paths.data`` at the job's own folder; returns the new root (None
    outside multirun or when the config already names one per job)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return None
    raw = OmegaConf.to_container(cfg.paths, resolve=False)["data"]
    if "${" in str(raw):
        return None
    hc = HydraConfig.get()
    sweep_file = Path(hc.sweep.dir) / "multirun.yaml"
    sweep_overrides = list(OmegaConf.load(sweep_file).hydra.overrides.task) if sweep_file.exists() else []
    params = OmegaConf.to_container(hc.sweeper.params, resolve=False) if hc.sweeper.get("params") else {}
    folder = job_folder(list(hc.overrides.task), swept_keys(sweep_overrides, params or {}))
    root = f"{str(raw).rstrip('/')}/{folder or f'job_{hc.job.num}'}"
    with open_dict(cfg):
        cfg.paths.data = root
    return root
