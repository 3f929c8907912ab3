"""A closed loop names why it ended: a NaN or inf in a measured state or in the model's
prediction stops it with that reason (it does not run on with "maximum iterations reached")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.closed_loop import (FINISHED, NONFINITE_PREDICTION, NONFINITE_STATE, RAN_FULL, STOP_REASONS,
                                  run_closed_loop)
from pipeline.dynamics import SystemDynamics
from pipeline.mpc.controller import LTVMPC, MPCSettings
from pipeline.plants.analytic import AnalyticPlant
from pipeline.systems import Pendulum
from pipeline.tasks import HoldTask

PERIOD = 0.05


def _pendulum():
    return Pendulum(mass=0.25, length=0.5, gravity=9.81)


def _controller(model):
    settings = MPCSettings(horizon=10, Q=[1.0, 0.1], R=[0.01], Q_f=[100.0, 10.0], x_ref=[0.0, 0.0],
                           u_lo=[-0.6], u_hi=[0.6])
    return LTVMPC(model, settings, [0])


class _BreaksAt(AnalyticPlant):
    """The analytic pendulum whose sensor reads ``value`` in θ̇ from step ``k`` on."""

    def __init__(self, k: int, value: float):
        super().__init__(_pendulum(), 1e-3)
        self.k, self.value, self.n = k, value, 0

    def reset(self, x):
        super().reset(x)
        self.n = 0

    def step(self, u, period):
        x = super().step(u, period)
        self.n += 1
        if self.n >= self.k:
            x = x.copy()
            x[1] = self.value
        return x


class _PredictsNaNBeyond(SystemDynamics):
    """The true model, except that it predicts NaN wherever a state has |θ| < ``theta``."""

    def __init__(self, theta: float):
        super().__init__(_pendulum(), PERIOD, 5)
        self.theta = theta

    def _near(self, x) -> bool:
        return bool((np.abs(np.atleast_2d(x)[:, 0]) < self.theta).any())

    def predict(self, x, u):
        out = super().predict(x, u)
        return np.full_like(out, np.nan) if self._near(x) else out

    def affine(self, x, u):
        A, B, C = super().affine(x, u)
        return (np.full_like(A, np.nan) if self._near(x) else A), B, C


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_a_non_finite_measurement_stops_the_loop(value):
    roll = run_closed_loop(_BreaksAt(7, value), _controller(SystemDynamics(_pendulum(), PERIOD, 5)),
                           np.array([0.3, 0.0]), PERIOD, 40, task=HoldTask([0.0, 0.0]))
    assert roll.stop_reason == NONFINITE_STATE
    assert len(roll.t) == 7  # the step that measured it is recorded, nothing after
    assert np.isfinite(roll.x).all() and not np.isfinite(roll.x_next[-1]).all()
    assert not roll.fell


def test_a_non_finite_prediction_stops_the_loop_before_applying_anything():
    plant = AnalyticPlant(_pendulum(), 1e-3)
    roll = run_closed_loop(plant, _controller(_PredictsNaNBeyond(0.2)), np.array([0.5, -2.0]), PERIOD, 60,
                           task=HoldTask([0.0, 0.0]))
    assert roll.stop_reason == NONFINITE_PREDICTION
    assert 0 < len(roll.t) < 60
    assert np.isfinite(roll.u).all() and np.isfinite(roll.x_next).all()
    assert all(s == "solved" for s in roll.status)


def test_a_clean_run_says_it_ran_its_duration():
    roll = run_closed_loop(AnalyticPlant(_pendulum(), 1e-3), _controller(SystemDynamics(_pendulum(), PERIOD, 5)),
                           np.array([0.3, 0.0]), PERIOD, 20, task=HoldTask([0.0, 0.0]))
    assert roll.stop_reason == RAN_FULL and len(roll.t) == 20
    assert {RAN_FULL, FINISHED, NONFINITE_STATE, NONFINITE_PREDICTION} <= set(STOP_REASONS)


def test_a_plan_past_the_models_reach_is_a_status_not_a_screen_of_warnings():
    """A pushed segway's nominal MPC once kept a plan reaching 1e4 rad/s (an unstable linearisation
    under saturated inputs); the model overflows along it. The step says so (status ``non-finite
    model``, the shifted plan's first input, clipped, applied) and numpy warns of nothing."""
    import warnings

    from conftest import segway

    from pipeline.mpc.controller import NONFINITE_MODEL

    model = SystemDynamics(segway(), PERIOD, 5)
    n = 10
    settings = MPCSettings(horizon=n, Q=[1.0] * 7, R=[0.1, 0.1], Q_f=[10.0] * 7, x_ref=[0.0] * 5 + [0.138, 0.0],
                           u_lo=[-6.0, -6.0], u_hi=[6.0, 6.0], candidate="shifted")
    mpc = LTVMPC(model, settings, [2, 5])
    x0 = np.array([0.68, 0.02, 0.15, 0.6, 0.59, -0.21, -1.1])
    wild = x0 + np.outer(np.geomspace(1.0, 1e4, n + 1), [1.0, 1.0, 0.5, 2.0, 2.0, 0.3, 5.0])
    mpc._plan = (wild, np.full((n, 2), 9.0))  # what the previous step left: far past anything physical
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        step = mpc.step(x0)
    assert step.status == NONFINITE_MODEL
    np.testing.assert_array_equal(step.u, [6.0, 6.0])
    with np.errstate(over="raise", invalid="raise"):  # the plan does overflow the model
        with pytest.raises(FloatingPointError):
            model.affine(wild[1:-1], np.full((n - 1, 2), 6.0))
