"""Rerun recordings of closed-loop runs (``.rrd`` files to open with ``rerun file.rrd``).

Their bytes differ between runs, so nothing in the DAG depends on them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr


def record_closed_loops(path: Path, app_id: str, runs: dict, state_names, input_names) -> Path:
    """Log each Rollout's states, inputs, one-step error (time series) and per-step plans."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(app_id)
    rec.save(str(path))
    for model, run in runs.items():
        t = rr.TimeColumn("t", duration=run.t)
        for i, name in enumerate(state_names):
            rec.send_columns(f"{model}/state/{name}", indexes=[t], columns=rr.Scalars.columns(scalars=run.x[:, i]))
        for i, name in enumerate(input_names):
            rec.send_columns(f"{model}/input/{name}", indexes=[t], columns=rr.Scalars.columns(scalars=run.u[:, i]))
        rec.send_columns(f"{model}/one_step_error", indexes=[t],
                         columns=rr.Scalars.columns(scalars=run.one_step_error))
        if run.plan_x is not None and run.plan_x.size:
            horizon = np.arange(run.plan_x.shape[1]) * run.period
            for k, tk in enumerate(run.t):
                rec.set_time("t", duration=float(tk))
                rec.log(f"{model}/plan/{state_names[0]}",
                        rr.LineStrips2D([np.column_stack([tk + horizon, run.plan_x[k, :, 0]])]))
    rec.flush()
    rec.disconnect()
    return path
