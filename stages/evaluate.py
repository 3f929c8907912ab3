"""evaluate: the closed loop (Algorithm 1) in the plant, once per model (GP, analytic)."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.closed_loop import Rollout, run_closed_loop
from pipeline.errors import ConfigError
from pipeline.metrics import time_to_hold, within_tolerance
from stages import common

def rollout_frame(roll: Rollout) -> pl.DataFrame:
    n = len(roll.t)
    return pl.DataFrame({
        "step": pl.Series(np.arange(n), dtype=pl.Int64), "t": pl.Series(roll.t, dtype=pl.Float64),
        "x": artifacts.array_column(roll.x), "u": artifacts.array_column(roll.u),
        "x_next": artifacts.array_column(roll.x_next), "x_pred_next": artifacts.array_column(roll.x_pred_next),
        "x_ref": artifacts.array_column(roll.x_ref),
        "goals_reached": pl.Series(roll.goals_reached, dtype=pl.Int64),
        "one_step_error": pl.Series(roll.one_step_error, dtype=pl.Float64),
        "plan_x": artifacts.array_column(roll.plan_x), "plan_u": artifacts.array_column(roll.plan_u),
        "status": pl.Series(roll.status, dtype=pl.String)})


def outcome(cfg, roll: Rollout, period: float) -> dict:
    """Task metrics stored in the artifact's meta."""
    task, system = cfg.system.closed_loop, common.system_model(cfg)
    if task.kind == "hold":
        inside = within_tolerance(roll.x_next, task.target, task.tolerance, system.angle_indices)
        t_hold = time_to_hold(roll.t, inside, period)
        return {"success": t_hold is not None, "time_to_target_s": t_hold}
    names = list(system.state_names)
    pitch = names.index("psi")
    dev = np.abs(roll.x_next[:, pitch] - task.target[pitch])
    last_goal = np.asarray(task.goals[-1], dtype=np.float64)
    final_distance = float(np.linalg.norm(roll.x_next[-1, [names.index("X"), names.index("Y")]] - last_goal))
    success = roll.goals_total_reached >= len(task.goals) and not roll.fell
    if task.final_radius is not None:
        success = success and final_distance <= task.final_radius
    return {"goals_total": len(task.goals), "goals_reached": int(roll.goals_total_reached), "fell": roll.fell,
            "success": success, "max_abs_pitch_dev": float(dev.max()), "duration_s": float(len(roll.t) * period),
            "final_distance_m": final_distance, "final_abs_pitch_dev": float(dev[-1])}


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
        dynamics = common.dynamics_for(cfg, name, model_path, period, "closed_loop.models")
        inputs = [model_path] if name == "gp" else []
        controller = common.make_controller(cfg, dynamics)
        with common.make_plant(cfg) as plant:
            roll = run_closed_loop(plant, controller, np.asarray(task.x0, dtype=np.float64), period, steps,
                                   task=common.make_task(cfg),
                                   stop_when_finished=task.kind == "goals" and task.stop_at_last_goal)
        read = {"task": common.plain(task), "mpc": common.plain(cfg.mpc), "model": name,
                "system": common.plain(cfg.system.params), "plant": cfg.system.plant}
        meta = {"model": name, "period": period, "state_names": list(system.state_names),
                "input_names": list(system.input_names), "stop_reason": roll.stop_reason, **outcome(cfg, roll, period)}
        artifacts.write_artifact(common.evaluated(cfg, name), rollout_frame(roll), artifacts.CLOSED_LOOP,
                                 config=read, inputs=inputs, meta=meta)
        n = len(roll.t)
        timing = pl.DataFrame({"step": pl.Series(np.arange(n), dtype=pl.Int64), "linearize_s": roll.linearize_s,
                               "solve_s": roll.solve_s, "step_s": roll.step_s})
        artifacts.write_artifact(common.timing(cfg, name), timing, artifacts.STEP_TIMING, config=read,
                                 meta={"model": name})
        summary = {k: v for k, v in meta.items() if k not in ("state_names", "input_names", "period")}
        print(f"evaluate: {summary} mean one-step error {roll.one_step_error.mean():.2e}")
