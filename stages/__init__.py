"""One thin module per stage: read input artifacts, call the maths, write outputs."""

from __future__ import annotations

import importlib
import logging
import time

from pipeline import artifacts
from pipeline.config import StageName

STAGES = tuple(s.value for s in StageName if s is not StageName.all)  # each a module stages/<name>.py


def run_stage(name: str, cfg) -> None:
    """Run stage ``name`` (or, for ``all``, every stage of ``cfg.stage.chain`` in order)."""
    from pipeline.errors import ConfigError

    if name == "all":
        for step in cfg.stage.chain:
            run_stage(step, cfg)
        return
    if name not in STAGES:
        raise ConfigError(f"unknown stage '{name}' (known: {', '.join(STAGES)}, all)")
    start = time.perf_counter()
    with artifacts.all_or_nothing():  # a stage that fails writes nothing
        importlib.import_module(f"stages.{name}").run(cfg)
    logging.getLogger(__name__).info(f"{name}: done in {time.perf_counter() - start:.1f} s "
                                     f"(system {cfg.system.name}, seed {cfg.seed})")
