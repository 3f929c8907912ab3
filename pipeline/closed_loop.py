"""Closed loop: a controller driving a plant with sample-and-hold inputs, every step recorded."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.mpc.controller import LTVMPC, NONFINITE_MODEL
from pipeline.plants.base import Plant
from pipeline.records import (FELL, FINISHED, NONFINITE_PREDICTION, NONFINITE_STATE, RAN_FULL, STOP_REASONS,
                              Rollout)
from pipeline.tasks import HoldTask


__all__ = ["Rollout", "run_closed_loop", "STOP_REASONS", "RAN_FULL", "FINISHED", "FELL", "NONFINITE_STATE",
           "NONFINITE_PREDICTION"]


def run_closed_loop(plant: Plant, controller: LTVMPC, x0: np.ndarray, period: float, steps: int,
                    task=None, input_noise: Callable[[], np.ndarray] | None = None,
                    stop_when_finished: bool = False, events: Callable[[float, Plant], None] | None = None) -> Rollout:
    """Reset the plant to ``x0`` and apply the controller's first input every ``period`` s.

    ``task`` sets the reference each step and detects falls (a fall ends the run);
    ``input_noise()`` is added to the applied input, clipped to the controller's bounds;
    ``events(t, plant)`` runs before each step (pushes). The run ends early, with its
    ``stop_reason``, when the task finishes (``stop_when_finished``), the robot falls, the plant
    returns a non-finite state, or the model predicts one (the step is then not applied).
    """
    task = task if task is not None else HoldTask(controller.x_ref)
    plant.reset(np.asarray(x0, dtype=np.float64))
    controller.reset()
    x = plant.state()
    keys = ("x", "u", "x_next", "x_pred_next", "x_ref", "goals", "plan_x", "plan_u", "status", "lin", "solve",
            "step")
    rec = {k: [] for k in keys}
    tightening_std = []  # σ_k the uncertainty-aware MPC tightened its bounds by (None from the others)
    fell, stop = False, RAN_FULL
    for k in range(steps):
        if not np.isfinite(x).all():
            stop = NONFINITE_STATE
            break
        if events is not None:
            events(k * period, plant)
        ref = task.reference(x)
        if stop_when_finished and task.finished:
            stop = FINISHED
            break
        controller.set_reference(ref)
        result = controller.step(x)
        if result.status == NONFINITE_MODEL:
            stop = NONFINITE_PREDICTION
            break
        u = result.u
        if input_noise is not None:
            u = controller.clip_input(u + input_noise())
        x_next = plant.step(u, period)
        x_pred = _same_branch(result.x_pred_next, x_next, controller.angles)
        for key, value in zip(keys, (x, u, x_next, x_pred, ref, task.goals_reached, result.plan_x,
                                     result.plan_u, result.status, result.linearize_s, result.solve_s,
                                     result.step_s)):
            rec[key].append(value)
        tightening_std.append(result.tightening_std)
        x = x_next
        if not np.isfinite(x).all():
            stop = NONFINITE_STATE
            break
        if task.fell(x, plant):
            fell, stop = True, FELL
            break
    task.reference(x)  # count a goal reached by the last step
    n = len(rec["x"])
    return Rollout(t=np.arange(n) * period, x=np.array(rec["x"]), u=np.array(rec["u"]),
                   x_next=np.array(rec["x_next"]), x_pred_next=np.array(rec["x_pred_next"]),
                   x_ref=np.array(rec["x_ref"]), goals_reached=np.array(rec["goals"], dtype=np.int64),
                   plan_x=np.array(rec["plan_x"]), plan_u=np.array(rec["plan_u"]), status=rec["status"],
                   linearize_s=np.array(rec["lin"]), solve_s=np.array(rec["solve"]), step_s=np.array(rec["step"]),
                   fell=fell, goals_total_reached=task.goals_reached, stop_reason=stop, period=period,
                   tightening_std=_stacked(tightening_std))


def _stacked(per_step: list) -> np.ndarray | None:
    """The steps' arrays stacked (n, …); None unless every step has one."""
    return np.array(per_step) if per_step and all(a is not None for a in per_step) else None


def _same_branch(x_pred: np.ndarray, x_next: np.ndarray, angles) -> np.ndarray:
    """The prediction with each angle moved by whole turns next to the plant's report of it
    (a plant may report an angle wrapped, or not: the one-step error is the physical one)."""
    x_pred = np.array(x_pred, dtype=np.float64)
    for i in angles:
        if np.isfinite(x_pred[i]) and np.isfinite(x_next[i]):
            x_pred[i] += 2 * np.pi * np.round((x_next[i] - x_pred[i]) / (2 * np.pi))
    return x_pred
