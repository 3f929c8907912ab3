"""The controller does not care which 2π copy of an angle the plant reports.

A plant reporting θ unwrapped (PyBullet's revolute joints do), wrapped into [−π, π), or shifted
by whole turns is the same physical state: the LTV-MPC must apply the same inputs. Before the
plan was moved into the measurement's branch by its next node, a plan stored in the wrapped
branch was shifted by the offset of the raw measurement and landed 2π away once the raw angle
left [−π, π) (the cart-pole's swing-up failed for it with the true model).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PARAMS
from pipeline.closed_loop import run_closed_loop
from pipeline.dynamics import SystemDynamics
from pipeline.mpc.controller import LTVMPC, MPCSettings
from pipeline.mpc.qp import QPSettings
from pipeline.plants.analytic import AnalyticPlant
from pipeline.systems import Pendulum

T = 0.05


class Reported(AnalyticPlant):
    """The analytic plant with θ reported as ``view(θ)`` (the dynamics run on the true θ)."""

    def __init__(self, system, physics_dt, view):
        super().__init__(system, physics_dt)
        self.view = view

    def state(self) -> np.ndarray:
        x = super().state()
        x[0] = self.view(x[0])
        return x

    def step(self, u, period):
        super().step(u, period)
        return self.state()


VIEWS = {"unwrapped": lambda a: a, "wrapped": lambda a: (a + math.pi) % (2 * math.pi) - math.pi,
         "two_turns_up": lambda a: a + 4 * math.pi}


def _inputs(view: str):
    system = Pendulum(**PARAMS)
    settings = MPCSettings(horizon=30, Q=[1.0, 0.1], R=[0.01], Q_f=[100.0, 10.0], u_lo=[-0.6], u_hi=[0.6],
                           trust_u=1.0, first_step_iterations=10, candidate="shifted", x_ref=[0.0, 0.0],
                           qp_form="condensed", qp=QPSettings())
    controller = LTVMPC(SystemDynamics(system, T, 5), settings, system.angle_indices)
    plant = Reported(system, 1e-3, VIEWS[view])
    roll = run_closed_loop(plant, controller, np.array([-math.pi, 0.0]), T, 120)
    return roll


@pytest.fixture(scope="module")
def unwrapped():
    return _inputs("unwrapped")


def test_the_swing_up_crosses_the_seam_and_succeeds(unwrapped):
    theta = unwrapped.x_next[:, 0]
    assert theta.min() < -math.pi - 0.1 or theta.max() > math.pi + 0.1  # the raw angle leaves [−π, π)
    wrapped_end = (theta[-20:] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(wrapped_end).max() < 0.05  # upright at the end


@pytest.mark.parametrize("view", ["wrapped", "two_turns_up"])
def test_the_inputs_do_not_depend_on_the_reported_branch(unwrapped, view):
    other = _inputs(view)
    # equal up to the rounding of θ ± 2πk (about 1e-15 rad, amplified by the QPs to ~1e-8 in u)
    np.testing.assert_allclose(other.u, unwrapped.u, rtol=0, atol=1e-7)
    np.testing.assert_allclose(other.one_step_error, unwrapped.one_step_error, rtol=0, atol=1e-7)
