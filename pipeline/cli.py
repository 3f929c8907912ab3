"""``python -m pipeline stage=<name> system=<name> [overrides]``: run one stage under Hydra."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from omegaconf.errors import OmegaConfBaseException

from pipeline.config import register_configs, validate
from pipeline.errors import PipelineError

register_configs()

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def main(cfg: DictConfig) -> None:
    from stages import run_stage

    try:
        validate(cfg)
    except OmegaConfBaseException as exc:
        print(f"error: config: {str(exc).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    try:
        run_stage(cfg.stage.name, cfg)
    except PipelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
