"""A plant that integrates an analytic model finely (RK4): the "ODE" simulator."""

from __future__ import annotations

import numpy as np

from pipeline.plants.base import Plant, substeps_for
from pipeline.systems.base import ControlSystem


class AnalyticPlant(Plant):
    """x(t+T) from RK4 on ẋ = f(x, u) with step ``physics_dt``."""

    def __init__(self, system: ControlSystem, physics_dt: float):
        self.system, self.physics_dt = system, physics_dt
        self.nx, self.nu = system.nx, system.nu
        self._x = np.zeros(self.nx)

    def reset(self, x: np.ndarray) -> None:
        self._x = np.asarray(x, dtype=np.float64).copy()

    def state(self) -> np.ndarray:
        return self._x.copy()

    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        n = substeps_for(period, self.physics_dt)
        self._x = self.system.step_numpy(self._x, np.asarray(u, dtype=np.float64), period, n)
        return self.state()
