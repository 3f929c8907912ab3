"""Dynamics models the MPC linearises: the learned GP, the affine baseline and the analytic
"true" model.

All expose ``predict(x, u) -> x⁺`` and ``affine(x̄, ū) -> (A, B, C)`` for batches of
points, with x⁺ ≈ A x + B u + C near (x̄, ū) over one hold period.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pipeline.affine import discrete_affine
from pipeline.gp.fast import FastMeanJacobian, as_index
from pipeline.gp.posterior import GPPosterior
from pipeline.linear_model import AffineFit
from pipeline.systems.base import ControlSystem


class DynamicsModel(Protocol):
    nx: int
    nu: int
    period: float

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def affine(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class OutputScatter:
    """A model of some states on some coordinates, written into the full state's layout: its
    outputs m (Q, n_out) into rows ``output_index`` of h (Q, nx), and ∂m/∂s (Q, n_out, d), s = [x;
    u][input_index], into ∂h/∂[x; u] (Q, nx, nx + nu); every other entry zero."""

    def __init__(self, output_index: list[int], input_index: list[int], nx: int, nu: int):
        self.nx, self.nu = nx, nu
        self.outputs, self.inputs = as_index(output_index), as_index(input_index)
        both = isinstance(self.outputs, slice) and isinstance(self.inputs, slice)
        self._jac_block = (self.outputs, self.inputs) if both else (
            np.array(output_index)[:, None], np.array(input_index)[None, :])

    def model_inputs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """s = [x; u][input_index] (Q, d)."""
        return np.concatenate([np.atleast_2d(x), np.atleast_2d(u)], axis=-1)[:, self.inputs]

    def __call__(self, m: np.ndarray, jac_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = m.shape[0]
        h = np.zeros((n, self.nx))
        jac = np.zeros((n, self.nx, self.nx + self.nu))
        h[:, self.outputs] = m
        jac[(slice(None),) + self._jac_block] = jac_s
        return h, jac


class IncrementDynamics:
    """x⁺ = x + h(x, u), with a model m(s) of Δx for the learned states: the layout both learned
    models share (:class:`GPDynamics`, :class:`AffineDynamics`).

    s = [x; u][input_index]; coordinates left out of s get zero Jacobian columns. The model's
    outputs are the states ``output_index``. The others may be planar kinematics
    (``kinematics = (X, Y, θ, v)`` state indices), propagated at the step's midpoint:

        ΔX = T v_m cos θ_m,  ΔY = T v_m sin θ_m,  v_m = v + Δv/2,  θ_m = θ + Δθ/2,

    with Δv, Δθ the model's increments (Jacobians by the chain rule). A subclass supplies
    :meth:`_mean_and_jacobian`: s (Q, d) -> m (Q, n_out), ∂m/∂s (Q, n_out, d).
    """

    def __init__(self, n_out: int, input_index: list[int], nx: int, nu: int, period: float,
                 output_index: list[int] | None = None, kinematics: tuple[int, int, int, int] | None = None,
                 what: str = "model"):
        self.output_index = list(range(nx)) if output_index is None else list(output_index)
        if n_out != len(self.output_index):
            raise ValueError(f"{what} has {n_out} outputs, expected {len(self.output_index)}")
        missing = sorted(set(range(nx)) - set(self.output_index))
        if missing and (kinematics is None or sorted(kinematics[:2]) != missing):
            raise ValueError(f"states {missing} are neither learned nor planar kinematics")
        self.input_index, self.kinematics = list(input_index), kinematics
        self.nx, self.nu, self.period = nx, nu, period
        self._scatter = OutputScatter(self.output_index, self.input_index, nx, nu)
        if kinematics is not None:
            ix, iy, ith, iv = kinematics
            self._planar_rows, self._planar_out = as_index([ith, iv]), as_index([ix, iy])
            self._planar_eye = np.zeros((2, nx + nu))
            self._planar_eye[0, ith] = self._planar_eye[1, iv] = 1.0

    def _mean_and_jacobian(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def increment_and_jacobian(self, x: np.ndarray, u: np.ndarray):
        """h (n, nx) and ∂h/∂[x; u] (n, nx, nx + nu)."""
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        h, jac = self._scatter(*self._mean_and_jacobian(self._scatter.model_inputs(x, u)))
        if self.kinematics is not None:
            self._planar(x, h, jac)
        return h, jac

    def _planar(self, x: np.ndarray, h: np.ndarray, jac: np.ndarray) -> None:
        ix, iy, ith, iv = self.kinematics
        T = self.period
        th_m = x[:, ith] + 0.5 * h[:, ith]
        v_m = x[:, iv] + 0.5 * h[:, iv]
        c, s = np.cos(th_m), np.sin(th_m)
        # ∂[θ_m, v_m]/∂[x; u] (n, 2, nx + nu), then ∂[ΔX, ΔY] = T [[−v_m s, c], [v_m c, s]] ∂[θ_m, v_m].
        d_mid = 0.5 * jac[:, self._planar_rows, :] + self._planar_eye
        dx, dy = T * v_m * c, T * v_m * s  # ΔX, ΔY
        chain = np.empty((x.shape[0], 2, 2))
        chain[:, 0, 0], chain[:, 0, 1] = -dy, T * c
        chain[:, 1, 0], chain[:, 1, 1] = dx, T * s
        h[:, ix], h[:, iy] = dx, dy
        jac[:, self._planar_out, :] = chain @ d_mid

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        h, _ = self.increment_and_jacobian(x, u)
        return x + h

    def affine(self, x: np.ndarray, u: np.ndarray):
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        h, jac = self.increment_and_jacobian(x, u)
        return discrete_affine(x, u, h, jac[:, :, : self.nx], jac[:, :, self.nx:])


class GPDynamics(IncrementDynamics):
    """x⁺ = x + h(x, u): the GP posterior mean of Δx for the learned states, in the layout of
    :class:`IncrementDynamics` (planar kinematics included). Means and Jacobians come from
    :class:`pipeline.gp.fast.FastMeanJacobian` (cached features, batched products).
    """

    def __init__(self, posterior: GPPosterior, input_index: list[int], nx: int, nu: int, period: float,
                 output_index: list[int] | None = None, kinematics: tuple[int, int, int, int] | None = None,
                 evaluator=None):
        super().__init__(posterior.n_out, input_index, nx, nu, period, output_index, kinematics, what="GP")
        self.posterior = posterior
        # evaluator(s) -> (m (Q, n_out), ∂m/∂s (Q, n_out, d)); also has .mean(s)
        self._fast = evaluator if evaluator is not None else FastMeanJacobian(posterior)

    def _mean_and_jacobian(self, s: np.ndarray):
        return self._fast(s)

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        if self.kinematics is None and self.output_index == list(range(self.nx)):
            return x + self._fast.mean(self._scatter.model_inputs(x, u))
        return super().predict(x, u)


class AffineDynamics(IncrementDynamics):
    """x⁺ = x + h(x, u) with Δx = W s + b for the learned states (:mod:`pipeline.linear_model`),
    in the layout of :class:`IncrementDynamics` (planar kinematics included).

    Without kinematics :meth:`affine` returns the model itself: A = I + W scattered into the
    columns ``input_index`` (x part), B likewise (u part), C = b up to rounding.
    """

    def __init__(self, fit: AffineFit, input_index: list[int], nx: int, nu: int, period: float,
                 output_index: list[int] | None = None, kinematics: tuple[int, int, int, int] | None = None):
        if fit.d != len(input_index):
            raise ValueError(f"affine fit has {fit.d} inputs, expected {len(input_index)} (input_index)")
        super().__init__(fit.n_out, input_index, nx, nu, period, output_index, kinematics, what="affine fit")
        self.fit = fit

    def _mean_and_jacobian(self, s: np.ndarray):
        return self.fit.mean_and_jacobian(s)


class SystemDynamics:
    """The analytic model's RK4 sample-and-hold map, linearised exactly by autograd."""

    def __init__(self, system: ControlSystem, period: float, substeps: int = 20):
        self.system, self.period, self.substeps = system, period, substeps
        self.nx, self.nu = system.nx, system.nu

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.system.step_numpy(np.atleast_2d(x), np.atleast_2d(u), self.period, self.substeps)

    def affine(self, x: np.ndarray, u: np.ndarray):
        return self.system.discrete_affine(np.atleast_2d(x), np.atleast_2d(u), self.period, self.substeps)


class ResidualDynamics:
    """x⁺ = F(x, u) + r(s): an analytic (nominal) model's RK4 map F corrected by a GP r of its
    residual x_{t+T} − F(x_t, u_t) on the learned states ``output_index`` (the paper's first
    future-work item: learn what the model misses, not the whole dynamics). States outside
    ``output_index`` (e.g. the segway's X, Y) keep the nominal prediction.

    Linearised at (x̄, ū) from the nominal model's exact (A_F, B_F, C_F) and the GP's Jacobian
    J = ∂r/∂[x; u] (scattered from s = [x; u][input_index]):

        A = A_F + J_x,   B = B_F + J_u,   C = C_F + r(s̄) − J_x x̄ − J_u ū.
    """

    def __init__(self, nominal: SystemDynamics, posterior: GPPosterior, input_index: list[int],
                 output_index: list[int], evaluator=None):
        if nominal.nx <= max(output_index) or posterior.n_out != len(output_index):
            raise ValueError(f"residual GP has {posterior.n_out} outputs for states {output_index} "
                             f"of a {nominal.nx}-state model")
        self.nominal, self.posterior = nominal, posterior
        self.nx, self.nu, self.period = nominal.nx, nominal.nu, nominal.period
        self.input_index, self.output_index = list(input_index), list(output_index)
        self._fast = evaluator if evaluator is not None else FastMeanJacobian(posterior)
        self._scatter = OutputScatter(self.output_index, self.input_index, self.nx, self.nu)

    def _residual(self, x: np.ndarray, u: np.ndarray):
        """r (n, nx) and ∂r/∂[x; u] (n, nx, nx + nu), zero outside the learned rows."""
        return self._scatter(*self._fast(self._scatter.model_inputs(x, u)))

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        r, _ = self._residual(x, u)
        return self.nominal.predict(x, u) + r

    def affine(self, x: np.ndarray, u: np.ndarray):
        x, u = np.atleast_2d(x), np.atleast_2d(u)
        A, B, C = self.nominal.affine(x, u)
        r, jac = self._residual(x, u)
        jx, ju = jac[:, :, : self.nx], jac[:, :, self.nx:]
        C = C + r - (jx @ x[..., None])[..., 0] - (ju @ u[..., None])[..., 0]
        return A + jx, B + ju, C
