"""Cart-pole: a cart on a rail with a uniform rod hinged on it (facts: shared/reference/cartpole.md).

State x = [p, ṗ, θ, θ̇]: cart position [m], its speed [m/s], rod angle from upright [rad]
(positive when the rod's top moves toward +p), its rate [rad/s]. Input u = [F], the force on
the cart along +p [N]. Cart mass M, rod mass m (inertia m l²/12 about its centre, which sits
l/2 from the hinge), rod length l, viscous cart friction b (force −b ṗ), gravity g.

From Lagrange's equations, with D = 4M + m + 3m sin²θ:

.. math::

    \\ddot p = \\frac{8F − 8bṗ − 3gm \\sin 2θ + 4lm θ̇^2 \\sin θ}{2D}, \\qquad
    \\ddot θ = \\frac{3\\,(−2F \\cos θ + 2(M + m) g \\sin θ + 2bṗ \\cos θ − \\tfrac{lm}{2} θ̇^2 \\sin 2θ)}{l D}
"""

from __future__ import annotations

import torch

from pipeline.systems.base import ControlSystem


class CartPole(ControlSystem):
    """Force-driven cart with a uniform rod; θ = 0 upright, θ = ±π hanging."""

    state_names = ("p", "p_dot", "theta", "theta_dot")
    input_names = ("F",)
    state_units = ("m", "m/s", "rad", "rad/s")  # for figures' axis labels
    input_units = ("N",)
    angle_states = ("theta",)
    inert_states = ("p",)  # f reads ṗ, θ, θ̇ and the force only
    holomorphic = True  # f: sums, products, quotients, powers, sin and cos only (complex-step Jacobians)

    def __init__(self, cart_mass: float, pole_mass: float, pole_length: float, friction: float, gravity: float):
        self.cart_mass, self.pole_mass, self.pole_length = float(cart_mass), float(pole_mass), float(pole_length)
        self.friction, self.gravity = float(friction), float(gravity)

    def f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        M, m, l, b, g = self.cart_mass, self.pole_mass, self.pole_length, self.friction, self.gravity
        p_dot, theta, theta_dot, force = x[..., 1], x[..., 2], x[..., 3], u[..., 0]
        s, c = torch.sin(theta), torch.cos(theta)
        s2 = 2 * s * c  # sin 2θ
        d = 4 * M + m + 3 * m * s**2
        p_ddot = (8 * force - 8 * b * p_dot - 3 * g * m * s2 + 4 * l * m * theta_dot**2 * s) / (2 * d)
        theta_ddot = 3 * (-2 * force * c + 2 * (M + m) * g * s + 2 * b * p_dot * c
                          - 0.5 * l * m * theta_dot**2 * s2) / (l * d)
        return torch.stack([p_dot, p_ddot, theta_dot, theta_ddot], dim=-1)
