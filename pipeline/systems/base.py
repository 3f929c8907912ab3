"""Analytic control-affine systems ẋ = f(x, u), their sample-and-hold discretisation and Jacobians.

All maths is torch float64 and batched over leading dimensions, so Jacobians come from
``torch.func`` and the same code serves the "true model" MPC and the tests.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch
from torch.func import jacrev, vmap


def wrap_angle(angle):
    """Wrap radians into [−π, π)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class NamedCoordinates:
    """nx, nu and the angle states' indices of anything with ``state_names``, ``input_names``
    and ``angle_states`` (the states on which the dynamics are 2π-periodic)."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    angle_states: tuple[str, ...] = ()

    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def nu(self) -> int:
        return len(self.input_names)

    @property
    def angle_indices(self) -> list[int]:
        return [self.state_names.index(name) for name in self.angle_states]


@dataclass(frozen=True)
class Coordinates(NamedCoordinates):
    """A system's named coordinates: what every stage needs to know of it, model or not."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    angle_states: tuple[str, ...] = ()
    units: tuple[str, ...] = ()  # optional: the unit of each state, then of each input ("m", "rad/s"), for figures

    def unit(self, name: str) -> str:
        """The unit of state or input ``name`` ('' where none is known)."""
        names = (*self.state_names, *self.input_names)
        return self.units[names.index(name)] if len(self.units) == len(names) and name in names else ""


class ControlSystem(NamedCoordinates, ABC):
    """ẋ = f(x, u) with named coordinates.

    Subclasses set ``state_names``, ``input_names`` and ``angle_states`` (the coordinates on
    which the dynamics are 2π-periodic) and implement :meth:`f`. A subclass whose :meth:`f` is
    holomorphic (built from +, −, ×, ÷, integer powers, sin, cos, exp only: no abs, clamp, where
    or comparisons) sets ``holomorphic = True``; :meth:`discrete_affine` then takes the complex
    step, exact to rounding and several times cheaper than reverse mode through RK4.
    """

    holomorphic: bool = False
    # True where the subclass also implements :meth:`f_array` (the same ẋ on numpy arrays, real or
    # complex): the RK4 map, its complex-step Jacobians and the numpy helpers then run in numpy,
    # without torch's per-call overhead on these small batches (the segway: about 6x faster).
    has_array_f: bool = False
    # States f does not read (ẋ does not depend on them: the segway's X, Y; a cart's position):
    # ∂F/∂x_j = e_j for them, so the complex step spends no direction there (but on state 0, whose
    # direction gives F: 1 of the segway's 9).
    inert_states: tuple[str, ...] = ()

    @property
    def coordinates(self) -> Coordinates:
        units = (*getattr(self, "state_units", ()), *getattr(self, "input_units", ()))
        return Coordinates(tuple(self.state_names), tuple(self.input_names), tuple(self.angle_states),
                           units if len(units) == self.nx + self.nu else ())

    @abstractmethod
    def f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Continuous dynamics ẋ, shape (..., nx), for x (..., nx), u (..., nu)."""

    def f_array(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`f` on numpy arrays (float or complex), for subclasses with ``has_array_f``."""
        raise NotImplementedError(f"{type(self).__name__} sets has_array_f but has no f_array")

    @property
    def _array_path(self) -> bool:
        """Whether to run in numpy: ``has_array_f``, and :meth:`f_array` defined by the class that
        defines :meth:`f` (a subclass overriding f alone keeps its own f, through torch)."""
        owner = next(c for c in type(self).__mro__ if "f" in c.__dict__)
        return self.has_array_f and "f_array" in owner.__dict__

    def step(self, x: torch.Tensor, u: torch.Tensor, period: float, substeps: int = 20) -> torch.Tensor:
        """x(t + T) under the held input u, by classical RK4 with ``substeps`` steps of T/substeps."""
        return rk4(self.f, x, u, period, substeps)

    def continuous_jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂f/∂x (n, nx, nx) and ∂f/∂u (n, nx, nu) at points x (n, nx), u (n, nu)."""
        xt, ut = _as_tensor(x), _as_tensor(u)
        jx, ju = vmap(jacrev(self.f, argnums=(0, 1)))(xt, ut)
        return jx.numpy(), ju.numpy()

    def discrete_affine(
        self, x: np.ndarray, u: np.ndarray, period: float, substeps: int = 20
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Affine model x⁺ ≈ A x + B u + C of the RK4 map F_T, linearised at (x̄, ū).

        A = ∂F/∂x, B = ∂F/∂u, C = F(x̄, ū) − A x̄ − B ū; shapes (n, nx, nx), (n, nx, nu), (n, nx).
        Holomorphic models: :meth:`_complex_step`; others: reverse mode (torch.func).
        """
        if self.holomorphic:
            x, u = np.atleast_2d(np.asarray(x, dtype=np.float64)), np.atleast_2d(np.asarray(u, dtype=np.float64))
            nxt, a, b = self._complex_step(x, u, period, substeps)
            c = nxt - np.einsum("nij,nj->ni", a, x) - np.einsum("nij,nj->ni", b, u)
            return a, b, c
        xt, ut = _as_tensor(x), _as_tensor(u)

        def flow(xi, ui):
            return self.step(xi, ui, period, substeps)

        a, b = vmap(jacrev(flow, argnums=(0, 1)))(xt, ut)
        with torch.no_grad():
            nxt = flow(xt, ut)
        c = nxt - torch.einsum("nij,nj->ni", a, xt) - torch.einsum("nij,nj->ni", b, ut)
        return a.numpy(), b.numpy(), c.numpy()

    COMPLEX_STEP = 1e-30  # h: Im F(z + i h e_j) / h = ∂F/∂z_j + O(h²), with no difference to cancel

    def _complex_step(self, x: np.ndarray, u: np.ndarray, period: float, substeps: int):
        """F (n, nx), ∂F/∂x (n, nx, nx), ∂F/∂u (n, nx, nu) of the RK4 map by the complex step: one
        batched complex evaluation at z̄ + i h e_j for every coordinate j of z = [x; u]. F is the
        real part of the first direction's (Re F(z̄ + i h e) = F(z̄) − O(h²): equal up to the
        rounding of complex arithmetic). x (n, nx), u (n, nu): float64, as discrete_affine passes them."""
        n, nx, nu = x.shape[0], x.shape[1], u.shape[1]
        # Direction 0 is always taken (F is its real part, as before inert states were skipped).
        inert = [j for j in (self.state_names.index(name) for name in self.inert_states) if j != 0]
        live = [j for j in range(nx + nu) if j not in inert]
        step = 1j * self.COMPLEX_STEP * np.eye(nx + nu)[live]  # (d', d): direction live[i] in row i
        z = np.concatenate([x, u], axis=1)[None, :, :] + step[:, None, :]  # (d', n, d)
        z = z.reshape(-1, nx + nu)
        if self._array_path:
            out = rk4(self.f_array, z[:, :nx], z[:, nx:], period, substeps)
        else:
            zt = torch.as_tensor(z)
            with torch.no_grad():
                out = self.step(zt[:, :nx], zt[:, nx:], period, substeps).numpy()
        out = out.reshape(len(live), n, nx)
        jac = np.zeros((n, nx, nx + nu))
        jac[:, :, live] = (out.imag / self.COMPLEX_STEP).transpose(1, 2, 0)
        jac[:, inert, inert] = 1.0  # x_j⁺ = x_j + ∫ (terms free of every inert state)
        return (np.ascontiguousarray(out[0].real), np.ascontiguousarray(jac[:, :, :nx]),
                np.ascontiguousarray(jac[:, :, nx:]))

    def f_numpy(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`f` on numpy arrays (float64)."""
        if self._array_path:
            return self.f_array(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64))
        with torch.no_grad():
            return self.f(_as_tensor(x), _as_tensor(u)).numpy()

    def step_numpy(self, x: np.ndarray, u: np.ndarray, period: float, substeps: int = 20) -> np.ndarray:
        """:meth:`step` on numpy arrays (float64)."""
        if self._array_path:
            return rk4(self.f_array, np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), period,
                       substeps)
        with torch.no_grad():
            return self.step(_as_tensor(x), _as_tensor(u), period, substeps).numpy()


def rk4(f, x, u, period: float, substeps: int):
    """x(t + T) of ẋ = f(x, u) under the held input u: classical RK4, ``substeps`` steps of
    h = T/substeps (x_{i+1} = x_i + h/6 (k₁ + 2k₂ + 2k₃ + k₄)); torch tensors or numpy arrays."""
    h = period / substeps
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _as_tensor(a) -> torch.Tensor:
    """A float64 tensor on ``a``'s memory; a read-only array (a Parquet column) is copied first, since
    torch tensors are always writable."""
    arr = np.asarray(a, dtype=np.float64)
    return torch.as_tensor(arr if arr.flags.writeable else arr.copy())
