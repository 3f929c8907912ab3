"""``python -m pipeline stage=<name> system=<name> [overrides]``: run one stage under Hydra.

Every input error prints one line ``error: <where>: <problem>`` on stderr and exits with status 2:
Hydra's composition errors (unknown key, wrong type, a config group option that does not exist,
override syntax), missing or out-of-range values (:func:`pipeline.config.check`) and the stages'
own errors (:class:`pipeline.errors.PipelineError`: artifacts, logs). With ``HYDRA_FULL_ERROR=1``
set by the user, composition errors show Hydra's full traceback instead.
"""

from __future__ import annotations

import logging
import os
import re
import sys

import hydra
import yaml
from hydra.errors import HydraException, MissingConfigException, OverrideParseException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from pipeline import CPU_NEUTRAL_NUMERICS
from pipeline.config import check, register_configs, validate
from pipeline.errors import PipelineError
from pipeline.multirun import separate_job_data
from pipeline.resources import conf_dir

register_configs()
# ${diffgp_numerics:} in a launcher config: the numerics pins a remote worker's environment needs
# (conf/hydra/launcher/ray_cluster.yaml), from their one definition.
OmegaConf.register_new_resolver("diffgp_numerics", lambda: OmegaConf.create(dict(CPU_NEUTRAL_NUMERICS)), replace=True)

CONF_DIR = str(conf_dir())  # the checkout's conf/, or the wheel's pipeline/conf (pipeline/resources.py)
INPUT_ERRORS = (PipelineError, OmegaConfBaseException, HydraException, yaml.YAMLError)


def describe(exc: BaseException) -> str:
    """``<where>: <problem>`` on one line for an input error.

    Where: the config key of the innermost OmegaConf error in the chain (Hydra wraps them), the
    missing ``group=option`` of a config group, the override or YAML file that does not parse,
    else ``config`` (a stage's own error names its file itself).
    """
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file:
        group, _, option = exc.missing_cfg_file.rpartition("/")
        options = f" (available: {', '.join(exc.options)})" if exc.options else ""
        return f"{group}={option}: no option '{option}' in config group '{group}'{options}"
    if isinstance(exc, OverrideParseException):
        return f"{exc.override}: {_first_line(exc)} (override syntax)"
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        return f"{mark.name}: malformed YAML at line {mark.line + 1}, column {mark.column + 1} ({exc.problem})"
    keyed = None
    cause: BaseException | None = exc
    while cause is not None:
        if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
            keyed = cause
        cause = cause.__cause__ or cause.__context__
    if keyed is not None:
        source = re.match(r"In '([^']+)':", str(exc))  # a config file of the composition
        where = keyed.full_key
        override = re.match(r"Error merging override \+*~?([^=\s]+)", str(exc))
        if override:  # OmegaConf keys a dict's entry from the dict: give the override's full path to it
            where = _full_key(override.group(1), where)
        return f"{where}: {_first_line(keyed)}" + (f" (in {source.group(1)})" if source else "")
    if isinstance(exc, PipelineError):
        return _first_line(exc)
    return f"config: {_first_line(exc)}"


def _full_key(override_key: str, key: str) -> str:
    """``key`` (a dotted path, maybe relative to a dict) as the prefix of ``override_key`` that
    ends with it: ``_full_key("system.logs.signals.nosuch.column", "nosuch")`` is
    ``system.logs.signals.nosuch``; ``key`` itself when it is not part of the override's path."""
    parts, tail = override_key.split("."), key.split(".")
    for i in range(len(parts) - len(tail), -1, -1):
        if parts[i:i + len(tail)] == tail:
            return ".".join(parts[:i + len(tail)])
    return key


def _first_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def _fail(exc: BaseException):
    print(f"error: {describe(exc)}", file=sys.stderr)
    sys.exit(2)


def run(cfg: DictConfig) -> None:
    """The Hydra task: check the composed config, then run its stage."""
    from stages import run_stage

    try:
        validate(cfg)
        check(cfg)
        logging.captureWarnings(True)  # warnings through the job's log (each shown once per place, as usual)
        root = separate_job_data(cfg)
        if root is not None:
            logging.getLogger(__name__).info(f"multirun job: paths.data={root}")
        run_stage(cfg.stage.name, cfg)
    except (PipelineError, OmegaConfBaseException) as exc:
        _fail(exc)  # here, not in main(): Hydra prints a line of its own for a failed job


_hydra_main = hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")(run)


def main() -> None:
    """The entry point: Hydra's, with its composition errors turned into one line."""
    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra then raises its errors instead of printing them
    try:
        _hydra_main()
    except INPUT_ERRORS as exc:
        if before == "1":
            raise
        _fail(exc)
    finally:
        if before is None:
            del os.environ["HYDRA_FULL_ERROR"]
        else:
            os.environ["HYDRA_FULL_ERROR"] = before
