"""evaluate: the closed loop (Algorithm 1) in the plant, once per model (GP, analytic)."""

from __future__ import annotations

import logging

import numpy as np

from pipeline import artifacts
from pipeline.closed_loop import Rollout, run_closed_loop
from pipeline.errors import ConfigError, PipelineError
from pipeline.metrics import time_to_hold, within_tolerance
from pipeline.parallel import forked_map
from stages import factories

log = logging.getLogger(__name__)


def outcome(cfg, roll: Rollout, period: float) -> dict:
    """Task metrics stored in the artifact's meta."""
    task, coords = cfg.system.closed_loop, factories.coordinates(cfg)
    if task.kind == "hold":
        inside = within_tolerance(roll.x_next, task.target, task.tolerance, coords.angle_indices)
        t_hold = time_to_hold(roll.t, inside, period)
        return {"success": t_hold is not None, "time_to_target_s": t_hold}
    position = [factories.state_index(cfg, n, "system.closed_loop.position") for n in task.position]
    last_goal = np.asarray(task.goals[-1], dtype=np.float64)
    final_distance = float(np.linalg.norm(roll.x_next[-1, position] - last_goal))
    success = roll.goals_total_reached >= len(task.goals) and not roll.fell
    if task.final_radius is not None:
        success = success and final_distance <= task.final_radius
    out = {"goals_total": len(task.goals), "goals_reached": int(roll.goals_total_reached), "fell": roll.fell,
           "success": success, "duration_s": float(len(roll.t) * period), "final_distance_m": final_distance,
           "time_to_last_goal_s": time_to_last_goal(roll, len(task.goals), period)}
    if task.pitch is not None:
        pitch = factories.state_index(cfg, task.pitch, "system.closed_loop.pitch")
        dev = np.abs(roll.x_next[:, pitch] - task.target[pitch])
        out.update(max_abs_pitch_dev=float(dev.max()), final_abs_pitch_dev=float(dev[-1]))
    return out


def time_to_last_goal(roll: Rollout, goals: int, period: float) -> float | None:
    """The time of the measurement that reached the last of ``goals`` (None: never reached): t_k of
    the first step with ``goals_reached[k] = goals`` (counted on that step's measurement), or the
    end of the run when a run stopped there (it stops before recording that step) or only its final
    state reached it."""
    reached = np.flatnonzero(np.asarray(roll.goals_reached) >= goals)
    if reached.size:
        return float(reached[0] * period)
    return float(len(roll.t) * period) if roll.goals_total_reached >= goals else None


def plugin_outcome(cfg, task, roll: Rollout, period: float) -> dict:
    """A plug-in task's :meth:`pipeline.tasks.Task.outcome`, checked: a dict with a bool ``success``."""
    result = task.outcome(roll, period)
    if not isinstance(result, dict) or not isinstance(result.get("success"), (bool, np.bool_)):
        raise PipelineError(f"system.closed_loop.kind: {cfg.system.closed_loop.kind}.outcome returned {result!r}, "
                            "not a dict with a bool 'success'")
    return {**result, "success": bool(result["success"]), "fell": bool(roll.fell),
            "goals_reached": int(result.get("goals_reached", roll.goals_total_reached))}


def _closed_loop_job(job) -> tuple[Rollout, dict | None]:
    """The task's closed loop with the MPC on model ``name`` (one plant, one controller of its own);
    with a plug-in task, also its outcome (the task object lives in this job)."""
    cfg, name, period, steps = job
    task = cfg.system.closed_loop
    controller = factories.controller_for(cfg, name, task.dataset, period, "closed_loop.models")
    plugin = factories.is_plugin_task(cfg)
    stop = (task.kind == "goals" or plugin) and task.stop_at_last_goal
    the_task = factories.make_task(cfg)
    with factories.make_plant(cfg) as plant:
        roll = run_closed_loop(plant, controller, np.asarray(task.x0, dtype=np.float64), period, steps,
                               task=the_task, stop_when_finished=stop)
    return roll, (plugin_outcome(cfg, the_task, roll, period) if plugin else None)


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    task = cfg.system.closed_loop
    if task is None:
        raise ConfigError(f"system '{cfg.system.name}' defines no closed-loop task (system.closed_loop)")
    coords, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    period = factories.dataset_config(cfg, task.dataset).period
    steps = int(round(task.duration_s / period))
    models = [str(m).lower() for m in task.models]  # YAML may read true as a bool
    # A model whose closed loop repeats another's (gp_select: a copy of the record it chose) reuses that run.
    shared = factories.shared_closed_loops(cfg, models, task.dataset)
    distinct = [name for name in models if name not in shared]
    ran = dict(zip(distinct, forked_map(_closed_loop_job, [(cfg, name, period, steps) for name in distinct],
                                        cfg.workers, progress=f"evaluate {cfg.system.name}: closed loops")))
    results = [ran[shared.get(name, name)] for name in models]
    for name, (roll, plugin) in zip(models, results):
        read = {"task": factories.plain(task), "mpc": factories.plain(cfg.mpc), "model": name,
                "system": factories.plain(cfg.system.params), "plant": cfg.system.plant,
                "plant_args": factories.plain(cfg.system.plant_args)}
        reused = {"same_run_as": shared[name]} if name in shared else {}
        own = {"model": name, "state_names": list(coords.state_names), "input_names": list(coords.input_names),
               **reused}
        meta = {**(plugin if plugin is not None else outcome(cfg, roll, period)), **own}  # (a plug-in's keys never replace these)
        roll.write(catalog.rollout(name), config=read, inputs=factories.model_inputs(cfg, name, task.dataset),
                   meta=meta)
        artifacts.write_artifact(catalog.timing(name), roll.timing_frame(), artifacts.STEP_TIMING, config=read,
                                 meta={"model": name, **reused})
        summary = {k: v for k, v in meta.items() if k not in ("state_names", "input_names")}
        log.info(f"evaluate: {summary} stop: {roll.stop_reason}; mean one-step error {roll.one_step_error.mean():.2e}")
