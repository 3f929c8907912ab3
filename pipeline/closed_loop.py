"""Closed loop: a controller driving a plant with sample-and-hold inputs, every step recorded."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.mpc.controller import LTVMPC
from pipeline.plants.base import Plant


@dataclass
class Rollout:
    """Per-step records of a closed-loop run (n steps)."""

    t: np.ndarray  # (n,) time of the measurement
    x: np.ndarray  # (n, nx) measured state
    u: np.ndarray  # (n, nu) applied input
    x_next: np.ndarray  # (n, nx) state after the hold
    x_pred_next: np.ndarray  # (n, nx) the plan's first predicted state
    plan_x: np.ndarray  # (n, N+1, nx)
    plan_u: np.ndarray  # (n, N, nu)
    status: list[str]
    linearize_s: np.ndarray
    solve_s: np.ndarray
    step_s: np.ndarray

    @property
    def one_step_error(self) -> np.ndarray:
        """‖x_pred_next − x_next‖₂ per step."""
        return np.linalg.norm(self.x_pred_next - self.x_next, axis=1)


def run_closed_loop(plant: Plant, controller: LTVMPC, x0: np.ndarray, period: float, steps: int) -> Rollout:
    """Reset the plant to ``x0`` and apply the controller's first input every ``period`` s."""
    plant.reset(np.asarray(x0, dtype=np.float64))
    controller.reset()
    x = plant.state()
    rec = {k: [] for k in ("x", "u", "x_next", "x_pred_next", "plan_x", "plan_u", "status", "lin", "solve", "step")}
    for _ in range(steps):
        result = controller.step(x)
        x_next = plant.step(result.u, period)
        for key, value in (("x", x), ("u", result.u), ("x_next", x_next), ("x_pred_next", result.x_pred_next),
                           ("plan_x", result.plan_x), ("plan_u", result.plan_u), ("status", result.status),
                           ("lin", result.linearize_s), ("solve", result.solve_s), ("step", result.step_s)):
            rec[key].append(value)
        x = x_next
    return Rollout(t=np.arange(steps) * period, x=np.array(rec["x"]), u=np.array(rec["u"]),
                   x_next=np.array(rec["x_next"]), x_pred_next=np.array(rec["x_pred_next"]),
                   plan_x=np.array(rec["plan_x"]), plan_u=np.array(rec["plan_u"]), status=rec["status"],
                   linearize_s=np.array(rec["lin"]), solve_s=np.array(rec["solve"]), step_s=np.array(rec["step"]))
