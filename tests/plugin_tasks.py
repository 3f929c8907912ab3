"""Tasks of one's own for the plug-in tests (``system.closed_loop.kind: plugin_tasks.Settle``)."""

from __future__ import annotations

import numpy as np

from pipeline.tasks import Task


class Settle(Task):
    """Hold ``target``; done once the first state has stayed within ``radius`` of it (wrapped by
    2π) for ``steps`` consecutive measurements; a fall when the second state exceeds ``max_rate``."""

    def __init__(self, target, radius: float, steps: int = 5, max_rate: float = 100.0):
        if radius <= 0:
            raise ValueError(f"radius must be positive, got {radius}")
        self.target, self.radius, self.steps, self.max_rate = np.asarray(target, float), radius, steps, max_rate
        self.inside = 0
        self.settled_at: int | None = None
        self.seen = 0

    def _near(self, x) -> bool:
        return abs((x[0] - self.target[0] + np.pi) % (2 * np.pi) - np.pi) < self.radius

    def reference(self, x):
        self.inside = self.inside + 1 if self._near(x) else 0
        if self.settled_at is None and self.inside >= self.steps:
            self.settled_at = self.seen
        self.seen += 1
        return self.target

    def fell(self, x, plant) -> bool:
        return abs(x[1]) > self.max_rate

    @property
    def finished(self) -> bool:
        return self.settled_at is not None

    def outcome(self, rollout, period):
        t = None if self.settled_at is None else self.settled_at * period
        return {"success": self.settled_at is not None, "time_to_target_s": t, "settle_steps": self.steps}


class Broken(Settle):
    """An outcome without a bool ``success``."""

    def outcome(self, rollout, period):
        return {"success": "yes"}


class NoOutcome(Task):
    """A task that never says what success is."""

    def __init__(self, target, radius: float):
        self.target = np.asarray(target, float)

    def reference(self, x):
        return self.target
