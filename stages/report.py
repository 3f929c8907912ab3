"""report: regenerate the figures, metrics.json and report.md under reports/<system>/.

Everything is computed from artifacts, so identical runs write identical bytes; wall-clock step
times (the evaluate stage's sidecar files) go to timing.md / timing.json beside the report,
untracked. The builder is the module ``system.report`` names (``build(cfg)``): the paper's
systems have their own (stages.report_pendulum, stages.report_segway); any other system gets
stages.report_generic.
"""

from __future__ import annotations

from pipeline.errors import ConfigError
from pipeline.plugins import locate_module


def run(cfg) -> None:
    builder = locate_module(cfg.system.report, "system.report")
    if not callable(getattr(builder, "build", None)):
        raise ConfigError(f"system.report: module '{cfg.system.report}' has no build(cfg)")
    builder.build(cfg)
