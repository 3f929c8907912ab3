"""report: regenerate the figures, metrics.json and report.md under reports/<system>/.

Everything is computed from artifacts, so identical runs write identical bytes; wall-clock step
times (the evaluate stage's sidecar files) go to timing.md / timing.json beside the report,
untracked. Each system family has its builder.
"""

from __future__ import annotations

import importlib

from pipeline.errors import ConfigError

BUILDERS = {"pendulum": "stages.report_pendulum", "segway": "stages.report_segway"}


def run(cfg) -> None:
    if cfg.system.model not in BUILDERS:
        raise ConfigError(f"no report for system model '{cfg.system.model}' (have: {', '.join(BUILDERS)})")
    importlib.import_module(BUILDERS[cfg.system.model]).build(cfg)
