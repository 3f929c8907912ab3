"""evaluate: the closed loop (Algorithm 1) in the plant, once per model (GP, true)."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.closed_loop import run_closed_loop
from pipeline.errors import ConfigError
from pipeline.metrics import time_to_hold, within_tolerance
from pipeline.mpc.controller import LTVMPC
from stages import common


def run(cfg) -> None:
    common.pin_threads(cfg.model.threads)
    task = cfg.system.closed_loop
    if task is None:
        raise ConfigError(f"system '{cfg.system.name}' defines no closed-loop task (system.closed_loop)")
    system = common.system_model(cfg)
    model_path = common.fitted(cfg, task.dataset)
    period = common.dataset_config(cfg, task.dataset).period
    steps = int(round(task.duration_s / period))
    for name in (str(m).lower() for m in task.models):  # YAML may read true as a bool
        if name == "gp":
            dynamics, inputs = common.load_gp_dynamics(model_path), [model_path]
        elif name == "true":
            dynamics, inputs = common.true_dynamics(cfg, period), []
        else:
            raise ConfigError(f"closed_loop.models: unknown model '{name}' (gp | true)")
        controller = LTVMPC(dynamics, common.mpc_settings(cfg), system.angle_indices)
        with common.make_plant(cfg) as plant:
            roll = run_closed_loop(plant, controller, np.asarray(task.x0, dtype=np.float64), period, steps)
        frame = pl.DataFrame({
            "step": pl.Series(np.arange(steps), dtype=pl.Int64), "t": pl.Series(roll.t, dtype=pl.Float64),
            "x": artifacts.array_column(roll.x), "u": artifacts.array_column(roll.u),
            "x_next": artifacts.array_column(roll.x_next), "x_pred_next": artifacts.array_column(roll.x_pred_next),
            "one_step_error": pl.Series(roll.one_step_error, dtype=pl.Float64),
            "plan_x": artifacts.array_column(roll.plan_x), "plan_u": artifacts.array_column(roll.plan_u),
            "status": pl.Series(roll.status, dtype=pl.String)})
        inside = within_tolerance(roll.x_next, task.target, task.tolerance, system.angle_indices)
        t_hold = time_to_hold(roll.t, inside, period)
        read = {"task": common.plain(task), "mpc": common.plain(cfg.mpc), "model": name,
                "system": common.plain(cfg.system.params), "plant": cfg.system.plant}
        meta = {"model": name, "period": period, "state_names": list(system.state_names),
                "input_names": list(system.input_names), "success": t_hold is not None,
                "time_to_target_s": t_hold}
        artifacts.write_artifact(common.evaluated(cfg, name), frame, artifacts.CLOSED_LOOP,
                                 config=read, inputs=inputs, meta=meta)
        timing = pl.DataFrame({"step": pl.Series(np.arange(steps), dtype=pl.Int64),
                               "linearize_s": roll.linearize_s, "solve_s": roll.solve_s,
                               "step_s": roll.step_s})
        artifacts.write_artifact(common.timing(cfg, name), timing, artifacts.STEP_TIMING, config=read,
                                 meta={"model": name})
        print(f"evaluate: {name}: success={t_hold is not None} time_to_target={t_hold} "
              f"mean one-step error {roll.one_step_error.mean():.2e}")
