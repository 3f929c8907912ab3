"""Every QP form as production drives it: one solver instance over ≥ 100 consecutive closed-loop
steps (warm starts, in-place updates), each step's QP re-solved by the Clarabel reference.

A form that solves one fresh QP right but reads stale or wrong data on its second update (osqp 1.1
reading a strided ``q`` as contiguous did exactly that) fails here on every step after the first.
"""

from __future__ import annotations

import math

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from conftest import segway

from pipeline.closed_loop import run_closed_loop
from pipeline.dynamics import SystemDynamics
from pipeline.mpc.controller import LTVMPC, QP_FORMS, MPCSettings
from pipeline.mpc.qp import LTVQP, REJECTED, QPSettings, update_osqp
from pipeline.mpc.reference_check import ReferenceCheckedQP
from pipeline.plants.analytic import AnalyticPlant
from pipeline.systems import Pendulum
from pipeline.tasks import GoalSequence, HoldTask

FIRST_INPUT_TOL = 1e-5
STEPS = 110


def _segway_replay(form: str, horizon: int):
    """The baseline segway MPC (conf/mpc/segway_sim.yaml weights, |u| ≤ 6) driving two far goals:
    about 45 % of the applied inputs saturate, so the active set changes step after step."""
    model = segway()
    target = [0.0, 0.0, 0.0, 0.0, 0.0, model.psi_eq, 0.0]
    settings = MPCSettings(horizon=horizon, Q=[10, 10, 0, 0, 10, 1, 10.0], R=[0.1, 0.1],
                           Q_f=[1000, 1000, 0, 1, 100, 100, 200.0], x_ref=target, u_lo=[-6.0, -6.0],
                           u_hi=[6.0, 6.0], first_step_iterations=3, candidate="shifted", qp_form=form)
    controller = LTVMPC(SystemDynamics(model, 0.05, 5), settings, model.angle_indices,
                        qp_class=ReferenceCheckedQP.of(QP_FORMS[form]))
    task = GoalSequence([[3.0, 0.0], [3.0, 3.0]], 1.0, target, position_index=(0, 1), pitch_index=5,
                        pitch_limit=1.0)
    roll = run_closed_loop(AnalyticPlant(model, 1e-3), controller, np.array(target), 0.05, STEPS, task=task)
    return controller.qp, roll


def _pendulum_replay(form: str):
    """The swing-up MPC (conf/mpc/pendulum.yaml) with an input trust region, a state trust region
    and a speed cap |θ̇| ≤ 5 that binds in the plans (on ~8 % of the planned speeds, measured), so bounds and the finite state rows' values
    change at every step."""
    model = Pendulum(mass=0.25, length=0.5, gravity=9.81)
    settings = MPCSettings(horizon=30, Q=[1.0, 0.1], R=[0.01], Q_f=[100.0, 10.0], x_ref=[0.0, 0.0],
                           u_lo=[-0.6], u_hi=[0.6], x_lo=[-math.inf, -5.0], x_hi=[math.inf, 5.0], trust_u=1.0,
                           trust_x=[2.0, 8.0], first_step_iterations=10, candidate="rollout", qp_form=form)
    controller = LTVMPC(SystemDynamics(model, 0.05, 5), settings, model.angle_indices,
                        qp_class=ReferenceCheckedQP.of(QP_FORMS[form]))
    roll = run_closed_loop(AnalyticPlant(model, 1e-3), controller, np.array([-math.pi, 0.0]), 0.05, STEPS,
                           task=HoldTask([0.0, 0.0]))
    return controller.qp, roll


def _assert_replay_exact(checked: ReferenceCheckedQP, roll, min_saturated: float):
    d = np.asarray(checked.first_input_diff)
    assert len(d) >= 100
    bad = [(i, checked.statuses[i], d[i]) for i in range(len(d)) if not d[i] <= FIRST_INPUT_TOL]
    assert not bad, f"{len(bad)} of {len(d)} steps off the reference, first: {bad[:3]}"
    # the replay is a real test of the active set: inputs sit on their bounds on many steps
    assert np.mean(np.isclose(np.abs(roll.u), np.abs(roll.u).max(), atol=1e-6)) >= min_saturated


@pytest.mark.parametrize("form", list(QP_FORMS))
def test_form_replays_the_segway_goal_loop_at_n20(form):
    checked, roll = _segway_replay(form, 20)
    _assert_replay_exact(checked, roll, 0.3)
    assert not roll.fell and roll.goals_total_reached >= 1


@pytest.mark.parametrize("form", [
    "condensed",
    pytest.param("sparse", marks=pytest.mark.xfail(
        strict=True, reason="measured: OSQP (ADMM) on the N = 40 segway QP stops at 20000 iterations on "
                            "about 15 of 110 steps; the closed loop then falls back to the shifted plan")),
])
def test_form_replays_the_segway_goal_loop_at_n40(form):
    checked, roll = _segway_replay(form, 40)
    _assert_replay_exact(checked, roll, 0.3)


@pytest.mark.parametrize("form", [
    "condensed",
    pytest.param("sparse", marks=pytest.mark.xfail(
        strict=True, reason="measured: OSQP (ADMM) on the sparse form is off the reference by more than 1e-5 on "
                            "some steps of this replay (speed cap 5 binding); DAQP on the condensed form: 1.3e-7")),
])
def test_form_replays_the_pendulum_swingup_with_trust_regions(form):
    checked, roll = _pendulum_replay(form)
    _assert_replay_exact(checked, roll, 0.2)
    assert np.mean(np.isclose(np.abs(roll.plan_x[:, 1:, 1]), 5.0, atol=1e-6)) > 0.02  # the cap binds


def test_update_hands_osqp_contiguous_data():
    """A strided q given to update_osqp must be read as its values: the same solution as a solver
    set up afresh with that q (osqp 1.1's own update reads a strided view's buffer as contiguous)."""
    P = sp.csc_matrix(np.diag([2.0, 4.0, 6.0]))
    A = sp.csc_matrix(np.eye(3))
    lo, hi = np.full(3, -1.0), np.full(3, 1.0)
    settings = {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True}
    table = np.array([[1.0, 9.0], [-3.0, 9.0], [0.5, 9.0]])
    strided = table[:, 0]
    assert not strided.flags.c_contiguous
    reused = osqp.OSQP()
    reused.setup(P=P, q=np.zeros(3), A=A, l=lo, u=hi, **settings)
    reused.solve()
    update_osqp(reused, q=strided, lo=lo, hi=hi)
    fresh = osqp.OSQP()
    fresh.setup(P=P, q=strided.copy(), A=A, l=lo, u=hi, **settings)
    np.testing.assert_allclose(reused.solve().x, fresh.solve().x, atol=1e-9)
    np.testing.assert_allclose(fresh.solve().x, [-0.5, 0.75, -1 / 12], atol=1e-9)


@pytest.mark.parametrize("form", list(QP_FORMS))
@pytest.mark.parametrize("bad", ["crossed bounds", "nan in A"])
def test_rejected_data_is_never_solved(form, bad):
    """After a good solve, data the solver cannot take gives a "data rejected" status (OSQP's own
    update would keep the previous problem and report "solved"); good data afterwards solves again."""
    rng = np.random.default_rng(3)
    nx, nu, N = 3, 1, 6
    qp = QP_FORMS[form](nx, nu, N, np.eye(nx), 0.1 * np.eye(nu), 10 * np.eye(nx), QPSettings())
    A = np.eye(nx)[None] + 0.1 * rng.normal(size=(N, nx, nx))
    B, C = rng.normal(size=(N, nx, nu)), np.zeros((N, nx))
    x_lo, x_hi = np.full((N + 1, nx), -np.inf), np.full((N + 1, nx), np.inf)
    u_lo, u_hi = np.full((N, nu), -1.0), np.full((N, nu), 1.0)
    args = dict(x0=np.ones(nx), A=A, B=B, C=C, x_ref=np.zeros(nx), x_lo=x_lo, x_hi=x_hi)
    assert qp.solve(**args, u_lo=u_lo, u_hi=u_hi).status == "solved"
    if bad == "crossed bounds":
        sol = qp.solve(**args, u_lo=u_lo + 0.5, u_hi=u_hi - 1.6)
    else:
        A_nan = A.copy()
        A_nan[2, 1, 0] = np.nan
        sol = qp.solve(**{**args, "A": A_nan}, u_lo=u_lo, u_hi=u_hi)
    assert sol.status.startswith(REJECTED), sol.status
    assert np.isnan(sol.u).all() and math.isnan(sol.objective)
    assert qp.solve(**args, u_lo=u_lo, u_hi=u_hi).status == "solved"


def test_sparse_form_ignores_bounds_on_the_fixed_initial_state():
    """x_0 = x̂ is fixed: a measured state outside a state bound must not make the QP infeasible
    (the condensed form and the reference both leave x_0's bounds out)."""
    nx, nu, N = 2, 1, 5
    qp = LTVQP(nx, nu, N, np.eye(nx), np.eye(nu), np.eye(nx))
    A, B, C = np.tile(np.eye(nx), (N, 1, 1)), np.ones((N, nx, nu)), np.zeros((N, nx))
    x_lo, x_hi = np.full((N + 1, nx), -5.0), np.full((N + 1, nx), 5.0)
    sol = qp.solve(np.array([7.0, 0.0]), A, B, C, np.zeros(nx), x_lo, x_hi, np.full((N, nu), -10.0),
                   np.full((N, nu), 10.0))
    assert sol.status == "solved" and sol.x[0, 0] == pytest.approx(7.0) and sol.x[1, 0] <= 5.0 + 1e-6
