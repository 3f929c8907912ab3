"""The 7-D Ninebot segway model (facts and check values: shared/reference/segway.md).

State x = [X, Y, θ, v, θ̇, ψ, ψ̇]: position of the axle centre in the world plane [m], heading
(yaw about +z, from the world x axis) [rad], forward speed along the heading [m/s], yaw rate
[rad/s], body pitch from vertical (positive leaning forward) [rad], pitch rate [rad/s].
Input u = [u₁, u₂] = [left, right] wheel commands; wheel torque = K·u [N·m].

With c = cos ψ, s = sin ψ, p = c₂c − a₂s, q = a₂c + c₂s, τ = K(u₁ + u₂) − 2b(v − rψ̇):

.. math::

    M(ψ) [v̇, ψ̈]ᵀ = [τ/r + m_b q (ψ̇² + θ̇²),\\; −τ + m_b g q + D_p(ψ) θ̇²]ᵀ

    I_z(ψ) θ̈ = (K L / 2r)(u₂ − u₁) − θ̇ (G_y(ψ) ψ̇ + m_b q v),
    \\qquad Ẋ = v cos θ, \\; Ẏ = v sin θ
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch

from pipeline.systems.base import ControlSystem

# The array namespaces the one implementation of f runs in (the same maths, op for op).
_TORCH = SimpleNamespace(cos=torch.cos, sin=torch.sin, stack=lambda parts: torch.stack(parts, dim=-1))
_NUMPY = SimpleNamespace(cos=np.cos, sin=np.sin, stack=lambda parts: np.stack(parts, axis=-1))


class Segway(ControlSystem):
    """The lab's planar-pitch segway model; 13 physical parameters (see the reference table)."""

    state_names = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot")
    input_names = ("u_left", "u_right")
    state_units = ("m", "m", "rad", "m/s", "rad/s", "rad", "rad/s")  # for figures' axis labels
    input_units = ("", "")  # wheel commands (torque K·u)
    angle_states = ("theta",)
    inert_states = ("X", "Y")  # f reads θ, v, θ̇, ψ, ψ̇ and the inputs only
    holomorphic = True  # f: sums, products, quotients, powers, sin and cos only (complex-step Jacobians)
    has_array_f = True  # f_array: the same f in numpy (the complex step and RK4 run there)

    def __init__(self, m_b: float, m_w: float, J_w: float, a2: float, c2: float, A2: float, B2: float,
                 C2: float, K: float, r: float, L: float, gravity: float, b: float):
        self.m_b, self.m_w, self.J_w = float(m_b), float(m_w), float(J_w)
        self.a2, self.c2, self.A2, self.B2, self.C2 = float(a2), float(c2), float(A2), float(B2), float(C2)
        self.K, self.r, self.L, self.g, self.b = float(K), float(r), float(L), float(gravity), float(b)

    @property
    def psi_eq(self) -> float:
        """Equilibrium pitch, where q(ψ) = 0: tan ψ = −a₂/c₂."""
        return math.atan2(-self.a2, self.c2)

    def f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self._f(x, u, _TORCH)

    def f_array(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._f(x, u, _NUMPY)

    def _f(self, x, u, xp):
        """ẋ of the module docstring, in the array namespace ``xp`` (cos, sin, stack)."""
        theta, v, theta_dot, psi, psi_dot = x[..., 2], x[..., 3], x[..., 4], x[..., 5], x[..., 6]
        u1, u2 = u[..., 0], u[..., 1]
        m_b, m_w, J_w, a2, c2, r = self.m_b, self.m_w, self.J_w, self.a2, self.c2, self.r
        c, s = xp.cos(psi), xp.sin(psi)
        p = c2 * c - a2 * s
        q = a2 * c + c2 * s
        tau = self.K * (u1 + u2) - 2 * self.b * (v - r * psi_dot)
        m11 = m_b + 2 * m_w + 2 * J_w / r**2
        m12 = m_b * p
        m22 = self.B2 + m_b * (a2**2 + c2**2)
        d_p = (self.C2 - self.A2 + m_b * (c2**2 - a2**2)) * s * c + a2 * c2 * m_b * xp.cos(2 * psi)
        rhs1 = tau / r + m_b * q * (psi_dot**2 + theta_dot**2)
        rhs2 = -tau + m_b * self.g * q + d_p * theta_dot**2
        det = m11 * m22 - m12**2
        v_dot = (m22 * rhs1 - m12 * rhs2) / det
        psi_ddot = (m11 * rhs2 - m12 * rhs1) / det
        i_z = (0.5 * self.L**2 * m_w + J_w * self.L**2 / (2 * r**2) + (self.C2 + m_b * a2**2) * c**2
               + (self.A2 + m_b * c2**2) * s**2 + 2 * a2 * c2 * m_b * s * c)
        g_y = (self.A2 - self.C2 + 2 * m_b * (c2**2 - a2**2)) * s * c + 2 * a2 * c2 * m_b * xp.cos(2 * psi)
        theta_ddot = (self.K * self.L / (2 * r) * (u2 - u1) - theta_dot * (g_y * psi_dot + m_b * q * v)) / i_z
        return xp.stack([v * xp.cos(theta), v * xp.sin(theta), theta_dot, v_dot, theta_ddot, psi_dot, psi_ddot])
