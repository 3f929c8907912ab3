"""Closed-loop tasks: what the reference is at each step and when a run ends.

A task of one's own is a :class:`Task` subclass named by its import path in
``system.closed_loop.kind`` (``kind: my_robot.tasks.Slalom``), built as
``cls(target=closed_loop.target, **closed_loop.task_args)``; the evaluate stage runs it and
stores :meth:`Task.outcome` in the rollout's meta (its ``success`` is what every report counts).
"""

from __future__ import annotations

import numpy as np


class Task:
    """The interface :func:`pipeline.closed_loop.run_closed_loop` drives.

    - ``reference(x)``: the MPC's reference x_ref (nx,) for the step from measured state x;
    - ``fell(x, plant)``: whether the run ends as a fall after reaching x;
    - ``finished``: whether the task is done (the run stops there with ``stop_at_last_goal``);
    - ``goals_reached``: an int the rollout records per step (0 for tasks without goals);
    - ``outcome(rollout, period)``: the run's result for the reports, a dict with a bool
      ``success`` and, optionally, ``time_to_target_s``, ``goals_reached``, ``goals_total``.
    """

    goals_reached: int = 0

    def reference(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def fell(self, x: np.ndarray, plant) -> bool:
        return False

    @property
    def finished(self) -> bool:
        return False

    def outcome(self, rollout, period: float) -> dict:
        raise NotImplementedError(f"{type(self).__name__}.outcome: a plug-in task says what success is")


class HoldTask(Task):
    """A fixed reference for the whole run (the pendulum's upright)."""

    def __init__(self, target):
        self.target = np.asarray(target, dtype=np.float64)
        self.goals_reached = 0

    def reference(self, x: np.ndarray) -> np.ndarray:
        return self.target

    def fell(self, x: np.ndarray, plant) -> bool:
        return False

    @property
    def finished(self) -> bool:
        return False


class GoalSequence(Task):
    """Drive (X, Y) through ``goals`` in order; the next goal once within ``radius``.

    The reference is ``base`` with its position coordinates replaced by the current goal, or,
    with ``lookahead``, by the point that far along the straight line to it.
    With ``cycle`` the sequence restarts after the last goal (data collection); otherwise the
    last goal is held and :attr:`finished` turns true. A fall: |x_p − base_p| > ``pitch_limit``
    for the pitch coordinate p, or the plant reporting its body on the ground.
    """

    def __init__(self, goals, radius: float, base, position_index=(0, 1), pitch_index: int | None = None,
                 pitch_limit: float | None = None, cycle: bool = False, lookahead: float | None = None):
        self.goals = np.asarray(goals, dtype=np.float64)
        self.radius, self.base = float(radius), np.asarray(base, dtype=np.float64)
        self.position_index, self.pitch_index = list(position_index), pitch_index
        self.pitch_limit, self.cycle, self.lookahead = pitch_limit, cycle, lookahead
        self.goals_reached = 0

    @property
    def current(self) -> int:
        return self.goals_reached % len(self.goals) if self.cycle else min(self.goals_reached, len(self.goals) - 1)

    @property
    def finished(self) -> bool:
        return not self.cycle and self.goals_reached >= len(self.goals)

    def reference(self, x: np.ndarray) -> np.ndarray:
        while not self.finished and np.linalg.norm(x[self.position_index] - self.goals[self.current]) < self.radius:
            self.goals_reached += 1
        ref = self.base.copy()
        goal, here = self.goals[self.current], x[self.position_index]
        gap = np.linalg.norm(goal - here)
        if self.lookahead is not None and gap > self.lookahead:
            goal = here + (goal - here) * (self.lookahead / gap)  # a carrot at most `lookahead` ahead
        ref[self.position_index] = goal
        return ref

    def fell(self, x: np.ndarray, plant) -> bool:
        if self.pitch_index is not None and self.pitch_limit is not None:
            if abs(x[self.pitch_index] - self.base[self.pitch_index]) > self.pitch_limit:
                return True
        touches = getattr(plant, "body_touches_ground", None)
        return bool(touches()) if touches is not None else False


class PushSchedule:
    """Pushes at given times: before the control step at t ≥ t_push, ``plant.push(impulse, duration)``."""

    def __init__(self, times, impulse: float, duration: float):
        self.times, self.impulse, self.duration = sorted(float(t) for t in times), float(impulse), float(duration)
        self.applied: list[float] = []

    def __call__(self, t: float, plant) -> None:
        while len(self.applied) < len(self.times) and t + 1e-9 >= self.times[len(self.applied)]:
            plant.push(self.impulse, self.duration)
            self.applied.append(t)

    def survived(self, fell: bool, end_time: float) -> int:
        """Pushes after which the run went on, without a fall, to the next push or the end."""
        if not fell:
            return len(self.applied)
        return sum(1 for k, _ in enumerate(self.applied)
                   if (self.times[k + 1] if k + 1 < len(self.times) else float("inf")) <= end_time)
