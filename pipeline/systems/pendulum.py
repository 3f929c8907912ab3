"""Inverted point-mass pendulum (facts: shared/reference/pendulum.md)."""

from __future__ import annotations

import torch

from pipeline.systems.base import ControlSystem


class Pendulum(ControlSystem):
    """θ̈ = (g/l) sin θ + u / (m l²); θ = 0 upright, θ = ±π hanging; u is a torque [N·m].

    State x = [θ (rad), θ̇ (rad/s)], input u = [u (N·m)]. No damping.
    """

    state_names = ("theta", "theta_dot")
    input_names = ("u",)
    state_units = ("rad", "rad/s")  # for figures' axis labels
    input_units = ("N·m",)
    angle_states = ("theta",)
    holomorphic = True  # f: sums, products, quotients, powers, sin and cos only (complex-step Jacobians)

    def __init__(self, mass: float, length: float, gravity: float):
        self.mass, self.length, self.gravity = float(mass), float(length), float(gravity)

    def f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        theta, theta_dot = x[..., 0], x[..., 1]
        accel = (self.gravity / self.length) * torch.sin(theta) + u[..., 0] / (self.mass * self.length**2)
        return torch.stack([theta_dot, accel], dim=-1)
