"""One thin module per stage: read input artifacts, call the maths, write outputs."""

from __future__ import annotations

import importlib
import json
import logging
import time

from pipeline import artifacts
from pipeline.config import StageName

STAGES = tuple(s.value for s in StageName if s is not StageName.all)  # each a module stages/<name>.py


# Keys whose value does not change a job's results (process counts) or says how to run it.
_NOT_RESULTS = ("workers", "resume", "model.workers")


def chain_hash(cfg) -> str:
    """sha256 of the resolved job config without the keys of ``_NOT_RESULTS``: what a finished
    chain's marker records, so that ``resume`` skips only a job that would compute the same."""
    from omegaconf import OmegaConf

    plain = OmegaConf.to_container(cfg, resolve=True)
    plain.pop("hydra", None)
    for key in _NOT_RESULTS:
        *parents, leaf = key.split(".")
        node = plain
        for part in parents:
            node = node.get(part, {})
        node.pop(leaf, None)
    return artifacts.sha256_json(plain)


def run_chain(cfg) -> None:
    """stage=all: every stage of ``cfg.stage.chain`` in order, then the job's finished marker.
    With ``resume``, a job whose marker records this config's hash is skipped (a sweep rerun after
    an interruption runs only the jobs that did not finish); any other marker is ignored."""
    from stages.factories import catalog

    marker, digest = catalog(cfg).chain_finished(), chain_hash(cfg)
    log = logging.getLogger(__name__)
    if cfg.resume and marker.exists():
        try:
            done = json.loads(marker.read_text())
        except (OSError, ValueError):
            done = {}
        if done.get("config_hash") == digest:
            log.info(f"all: skipped: this job finished before with the same config ({marker})")
            return
    marker.unlink(missing_ok=True)  # an interrupted rerun must not leave the last run's marker standing
    for step in cfg.stage.chain:
        run_stage(step, cfg)
    artifacts.write_json_atomic(marker, {"chain": list(cfg.stage.chain), "config_hash": digest})


def run_stage(name: str, cfg) -> None:
    """Run stage ``name`` (or, for ``all``, :func:`run_chain`)."""
    from pipeline.errors import ConfigError

    if name == "all":
        run_chain(cfg)
        return
    if name not in STAGES:
        raise ConfigError(f"unknown stage '{name}' (known: {', '.join(STAGES)}, all)")
    start = time.perf_counter()
    with artifacts.all_or_nothing():  # a stage that fails writes nothing
        importlib.import_module(f"stages.{name}").run(cfg)
    logging.getLogger(__name__).info(f"{name}: done in {time.perf_counter() - start:.1f} s "
                                     f"(system {cfg.system.name}, seed {cfg.seed})")
