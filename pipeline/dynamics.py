"""Dynamics models the MPC linearises: the learned GP and the analytic "true" model.

Both expose ``predict(x, u) -> x⁺`` and ``affine(x̄, ū) -> (A, B, C)`` for batches of
points, with x⁺ ≈ A x + B u + C near (x̄, ū) over one hold period.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pipeline.affine import discrete_affine
from pipeline.gp.posterior import GPPosterior
from pipeline.systems.base import ControlSystem


class DynamicsModel(Protocol):
    nx: int
    nu: int
    period: float

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def affine(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class GPDynamics:
    """x⁺ = x + m(s), s = [x; u][input_index]: the GP posterior mean of Δx.

    Coordinates left out of s (``input_index``) get zero Jacobian columns.
    """

    def __init__(self, posterior: GPPosterior, input_index: list[int], nx: int, nu: int, period: float):
        if posterior.n_out != nx:
            raise ValueError(f"GP has {posterior.n_out} outputs, system has {nx} states")
        self.posterior, self.input_index = posterior, list(input_index)
        self.nx, self.nu, self.period = nx, nu, period

    def _inputs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([np.atleast_2d(x), np.atleast_2d(u)], axis=-1)[:, self.input_index]

    def increment_and_jacobian(self, x: np.ndarray, u: np.ndarray):
        """h (n, nx) and ∂h/∂[x; u] (n, nx, nx + nu)."""
        m, jac_s = self.posterior.mean_and_jacobian(self._inputs(x, u))
        jac = np.zeros((m.shape[0], self.nx, self.nx + self.nu))
        jac[:, :, self.input_index] = jac_s
        return m, jac

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        return x + self.posterior.mean(self._inputs(x, u))

    def affine(self, x: np.ndarray, u: np.ndarray):
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        h, jac = self.increment_and_jacobian(x, u)
        return discrete_affine(x, u, h, jac[:, :, : self.nx], jac[:, :, self.nx:])


class SystemDynamics:
    """The analytic model's RK4 sample-and-hold map, linearised exactly by autograd."""

    def __init__(self, system: ControlSystem, period: float, substeps: int = 20):
        self.system, self.period, self.substeps = system, period, substeps
        self.nx, self.nu = system.nx, system.nu

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.system.step_numpy(np.atleast_2d(x), np.atleast_2d(u), self.period, self.substeps)

    def affine(self, x: np.ndarray, u: np.ndarray):
        return self.system.discrete_affine(np.atleast_2d(x), np.atleast_2d(u), self.period, self.substeps)
