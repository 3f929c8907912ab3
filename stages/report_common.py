"""Helpers shared by the system reports: reading closed loops, timing, output files."""

from __future__ import annotations

import numpy as np

from pipeline import artifacts
from pipeline.recording import record_closed_loops
from stages import common


def load_run(cfg, name: str) -> dict:
    """The ``evaluate`` rollout of model ``name``."""
    return load_rollout(common.evaluated(cfg, name))


def load_rollout(path) -> dict:
    """A ``closed_loop`` artifact as arrays, with its meta and period."""
    art = artifacts.read_artifact(path, artifacts.CLOSED_LOOP)
    run = {c: artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next", "x_pred_next", "x_ref", "plan_x")}
    run.update(t=art.frame["t"].to_numpy(), one_step_error=art.frame["one_step_error"].to_numpy(),
               status=art.frame["status"].to_list(), period=art.meta["period"], meta=art.meta)
    return run


def timing_metrics(cfg, name: str, period: float) -> dict:
    art = artifacts.read_artifact(common.timing(cfg, name), artifacts.STEP_TIMING)
    step_ms = 1e3 * art.frame["step_s"].to_numpy()
    return {"p50_ms": float(np.percentile(step_ms, 50)), "p95_ms": float(np.percentile(step_ms, 95)),
            "max_ms": float(step_ms.max()), "steps_over_period": int(np.sum(step_ms > 1e3 * period))}


def write_outputs(cfg, metrics: dict, markdown: str, runs: dict) -> None:
    """metrics.json and report.md under reports/<system>/, and the (untracked) rerun recording."""
    out = common.report_dir(cfg)
    if cfg.report.rerun and runs:
        first = next(iter(runs.values()))["meta"]
        rrd = record_closed_loops(common.stage_dir(cfg, "recordings") / "closed_loop.rrd",
                                  f"diffgp_{cfg.system.name}", runs, first["state_names"], first["input_names"])
        print(f"report: rerun recording {rrd} (not tracked; open with `rerun {rrd}`)")
    artifacts.write_json_atomic(out / "metrics.json", metrics)
    artifacts.write_bytes_atomic(out / "report.md", markdown.encode())


def fmt(v, spec=".3g") -> str:
    return "—" if v is None else (format(v, spec) if isinstance(v, float) else str(v))
