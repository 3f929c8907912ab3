"""The cart-pole model against the reference's check values, and its PyBullet plant against the model.

Facts: shared/reference/cartpole.md (M = m = 0.5 kg, l = 0.5 m, b = 0.1 N·s/m, g = 9.82 m/s²).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import torch

from conftest import run_cli

from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.pybullet_cartpole import PyBulletCartPole, cartpole_urdf
from pipeline.systems.cartpole import CartPole

PARAMS = {"cart_mass": 0.5, "pole_mass": 0.5, "pole_length": 0.5, "friction": 0.1, "gravity": 9.82}


def cartpole(**overrides) -> CartPole:
    return CartPole(**{**PARAMS, **overrides})


# --- the model -------------------------------------------------------------------------------
# (p, ṗ, θ, θ̇, F) -> (p̈, θ̈), computed from the reference's equations independently of the project
CHECK_VALUES = [
    ((0.0, 0.0, 0.1, 0.0, 0.0), (-0.5818006650, 4.6777747096)),
    ((0.0, 0.0, 0.0, 0.0, 1.0), (1.6, -4.8)),
    ((0.2, 0.5, math.pi, 1.0, 3.0), (4.72, 14.16)),
    ((-0.3, -1.0, 2.0, -2.0, -5.0), (-3.2638489892, 22.7131808988)),
]


def test_names_and_layout():
    s = cartpole()
    assert s.state_names == ("p", "p_dot", "theta", "theta_dot")
    assert s.input_names == ("F",)
    assert s.angle_indices == [2] and (s.nx, s.nu) == (4, 1)


@pytest.mark.parametrize(("xu", "accel"), CHECK_VALUES)
def test_f_check_values(xu, accel):
    x, u = np.array([xu[:4]]), np.array([xu[4:]])
    xdot = cartpole().f_numpy(x, u)[0]
    np.testing.assert_array_equal(xdot[[0, 2]], x[0, [1, 3]])  # ṗ and θ̇ pass through exactly
    np.testing.assert_allclose(xdot[[1, 3]], accel, rtol=0, atol=1e-9)


def test_f_batched_over_leading_dims():
    s = cartpole()
    x = torch.randn(3, 5, 4, dtype=torch.float64)
    u = torch.randn(3, 5, 1, dtype=torch.float64)
    out = s.f(x, u)
    assert out.shape == (3, 5, 4)
    torch.testing.assert_close(out[2, 1], s.f(x[2, 1], u[2, 1]), rtol=0, atol=0)


def test_f_is_periodic_in_theta_and_independent_of_p():
    rng = np.random.default_rng(4)
    x = rng.uniform([-2, -3, -np.pi, -8], [2, 3, np.pi, 8], (30, 4))
    u = rng.uniform(-10, 10, (30, 1))
    s = cartpole()
    base = s.f_numpy(x, u)
    np.testing.assert_allclose(s.f_numpy(x + [0, 0, 2 * np.pi, 0], u), base, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.f_numpy(x + [5.0, 0, 0, 0], u), base, rtol=0, atol=0)


def test_upright_and_hanging_are_equilibria():
    xdot = cartpole().f_numpy(np.array([[0.0, 0, 0, 0], [1.0, 0, math.pi, 0]]), np.zeros((2, 1)))
    np.testing.assert_allclose(xdot, 0.0, rtol=0, atol=1e-14)


def test_upright_linearisation_check_values():
    A, B = cartpole().continuous_jacobians(np.zeros((1, 4)), np.zeros((1, 1)))
    A_ref = np.array([[0, 1, 0, 0], [0, -0.16, -5.892, 0], [0, 0, 0, 1], [0, 0.48, 47.136, 0]])
    np.testing.assert_allclose(A[0], A_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B[0], [[0.0], [1.6], [0.0], [-4.8]], rtol=0, atol=1e-12)
    eig = np.linalg.eigvals(A[0])
    np.testing.assert_allclose(eig.imag, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sort(eig.real), [-6.896, -0.100, 0.0, 6.836], rtol=0, atol=5e-4)


# --- the PyBullet plant against RK4 of the model ---------------------------------------------------
PERIOD, STEPS = 0.05, 20  # 1 s of inputs held for the control period
# near upright, hanging at rest, fast, across the ±π seam, fast the other way
STARTS = np.array([[0.0, 0.0, 0.1, 0.0], [0.0, 0.0, math.pi, 0.0], [0.5, -1.0, 2.0, 3.0],
                   [-0.3, 1.0, -1.0, -2.0], [0.0, 2.0, -2.5, 5.0]])
INPUTS = np.random.default_rng(0).uniform(-10.0, 10.0, (STEPS, len(STARTS), 1))  # F [N], |F| ≤ 10
# Measured max |PyBullet − RK4| over these runs at physics_dt = 1e-4: 6.2e-3 (θ̇ of the first
# start, which swings to 14 rad/s); the error is PyBullet's semi-implicit Euler, first order in
# physics_dt (the ratio test below measures 2.00). 2e-2 leaves a 3× margin and is still 27× below
# what a 10 % error in any one parameter, or dropping the friction, does over the same runs
# (measured ≥ 0.55, friction the smallest; see the sensitivity test).
PLANT_TOL = 2e-2
# Richardson: 2 x(dt) − x(2 dt) cancels the first-order term; measured 2.4e-6 at dt = 1e-4.
# 2e-5 is 300× below the raw error, so nothing but the integrator's O(dt) term separates the
# plant from the equations (no inertia, friction or sign mistake hides under PLANT_TOL).
RICHARDSON_TOL = 2e-5


def plant_runs(physics_dt: float) -> np.ndarray:
    """The plant's states after each hold, (starts, STEPS, 4)."""
    out = []
    with PyBulletCartPole(physics_dt, **PARAMS) as plant:
        for i, x0 in enumerate(STARTS):
            plant.reset(x0)
            out.append([plant.step(INPUTS[k, i], PERIOD) for k in range(STEPS)])
    return np.array(out)


def rk4_runs(system: CartPole, physics_dt: float = 1e-3) -> np.ndarray:
    """RK4 at ``physics_dt`` (AnalyticPlant's map), all starts as one batch: (starts, STEPS, 4).
    At 1e-3 it is converged to 3e-9 (halving the step changes it by that much)."""
    x, out = STARTS.copy(), []
    n = round(PERIOD / physics_dt)
    for k in range(STEPS):
        x = system.step_numpy(x, INPUTS[k], PERIOD, n)
        out.append(x)
    return np.stack(out, axis=1)


@pytest.fixture(scope="module")
def runs():
    return {"ode": rk4_runs(cartpole()), 1e-4: plant_runs(1e-4), 2e-4: plant_runs(2e-4)}


def test_reference_is_analytic_plant(runs):
    plant = AnalyticPlant(cartpole(), physics_dt=1e-3)
    plant.reset(STARTS[2])
    got = np.array([plant.step(INPUTS[k, 2], PERIOD) for k in range(5)])  # the first 5 holds
    np.testing.assert_allclose(got, runs["ode"][2, :5], rtol=0, atol=1e-12)


def test_pybullet_matches_rk4(runs):
    assert np.abs(runs["ode"] - STARTS[:, None]).max(axis=(1, 2)).min() > 1.0  # every run moves
    np.testing.assert_allclose(runs[1e-4], runs["ode"], rtol=0, atol=PLANT_TOL)


def test_pybullet_error_is_first_order_and_only_that(runs):
    e1 = np.abs(runs[1e-4] - runs["ode"]).max(axis=(1, 2))
    e2 = np.abs(runs[2e-4] - runs["ode"]).max(axis=(1, 2))
    np.testing.assert_allclose(e2 / e1, 2.0, rtol=0.05)
    np.testing.assert_allclose(2 * runs[1e-4] - runs[2e-4], runs["ode"], rtol=0, atol=RICHARDSON_TOL)


def test_plant_tolerance_catches_a_wrong_parameter(runs):
    """A 10 % error in any one parameter (or no friction) moves these runs far beyond PLANT_TOL.
    (RK4 at 5 ms here: 2.5e-6 from the 1 ms runs, nothing against a bound of 0.1.)"""
    for key, value in (("cart_mass", 0.55), ("pole_mass", 0.55), ("pole_length", 0.55), ("friction", 0.0),
                       ("gravity", 9.82 * 1.1)):
        wrong = rk4_runs(cartpole(**{key: value}), physics_dt=5e-3)
        assert np.abs(wrong - runs["ode"]).max() > 5 * PLANT_TOL, key


def test_urdf_carries_the_reference_inertias():
    with PyBulletCartPole(1e-4, **PARAMS) as plant:
        cl = plant._client
        cart, pole = (cl.getDynamicsInfo(plant._body, j) for j in (0, 1))
        assert cart[0] == 0.5 and pole[0] == 0.5
        np.testing.assert_allclose(pole[2][:2], [0.5 * 0.5**2 / 12] * 2, rtol=1e-12)
        np.testing.assert_allclose(pole[3], [0.0, 0.0, 0.25], rtol=0, atol=1e-12)  # centre l/2 up the rod
    text = cartpole_urdf(1.0, 0.2, 1.0)
    assert 'type="prismatic"' in text and 'type="continuous"' in text
    assert f'iyy="{0.2 / 12!r}"' in text


def test_reset_reads_back_and_holds_compose():
    with PyBulletCartPole(1e-4, **PARAMS) as plant:
        for x in ([0.7, -1.3, 2.9, 4.0], [-1.5, 0.2, -0.4, -6.0]):
            plant.reset(np.array(x))
            np.testing.assert_array_equal(plant.state(), x)
        # one 0.1 s hold equals two 0.05 s holds, and a reset replays bit for bit
        plant.reset(STARTS[2])
        one = plant.step(np.array([3.0]), 0.1)
        plant.reset(STARTS[2])
        plant.step(np.array([3.0]), 0.05)
        two = plant.step(np.array([3.0]), 0.05)
        assert one.tobytes() == two.tobytes()
        with pytest.raises(ValueError, match="not a multiple"):
            plant.step(np.array([0.0]), 0.01005)
        urdf_dir = plant.urdf_path.parent
        assert plant.urdf_path.is_file()
    assert not os.path.exists(urdf_dir)  # close removed the generated URDF


def test_theta_sign_convention():
    """θ > 0 with the rod's top toward +p: pushing the cart toward +p tips the rod back (θ̈ < 0),
    and from a small positive θ gravity pulls the top further toward +p."""
    with PyBulletCartPole(1e-4, **PARAMS) as plant:
        plant.reset(np.zeros(4))
        x = plant.step(np.array([1.0]), 0.05)
        assert x[1] > 0 and x[3] < 0
        plant.reset(np.array([0.0, 0.0, 0.05, 0.0]))
        x = plant.step(np.array([0.0]), 0.05)
        assert x[3] > 0 and x[1] < 0


# --- the closed loop's QPs on the fast path, against the reference -------------------------------
def _swingup_replay(horizon: int, steps: int):
    """conf/mpc/cartpole.yaml's swing-up MPC with the true model on the RK4 plant, every QP
    re-solved by the Clarabel reference (one solver instance over the whole run)."""
    import math

    from pipeline.closed_loop import run_closed_loop
    from pipeline.dynamics import SystemDynamics
    from pipeline.mpc.controller import QP_FORMS, LTVMPC, MPCSettings
    from pipeline.mpc.reference_check import ReferenceCheckedQP
    from pipeline.plants.analytic import AnalyticPlant

    model = CartPole(**PARAMS)
    settings = MPCSettings(horizon=horizon, Q=[5.0, 0.1, 10.0, 0.1], R=[0.01], Q_f=[5.0, 0.1, 10.0, 0.1],
                           x_ref=[0.0] * 4, u_lo=[-10.0], u_hi=[10.0], trust_u=3.0, first_step_iterations=10,
                           candidate="shifted", qp_form="condensed")
    controller = LTVMPC(SystemDynamics(model, 0.05, 5), settings, model.angle_indices,
                        qp_class=ReferenceCheckedQP.of(QP_FORMS["condensed"]))
    roll = run_closed_loop(AnalyticPlant(model, 1e-3), controller, np.array([0.0, 0.0, math.pi, 0.0]), 0.05,
                           steps)
    return np.asarray(controller.qp.first_input_diff), roll


def test_the_fast_path_solves_the_swingup_qps_exactly_at_n20():
    """The horizon the cart-pole runs at: DAQP's first input within 1e-5 of the reference on every
    step of a swing-up and balance (the QP's condition number is ~1e6 at N = 20)."""
    diff, roll = _swingup_replay(20, 100)
    assert len(diff) >= 100 and diff.max() <= 1e-5, diff.max()  # measured: 2.9e-9 (every solve, first-step SQP too)
    theta = (roll.x_next[-20:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(theta).max() < 0.05  # upright at the end: the replay covers the swing and the balance


def test_the_fast_path_solves_the_swingup_qps_exactly_at_n40():
    """Twice the horizon: cond(P) of the condensed Hessian reaches ~9e11 near the upright, where
    DAQP handed P itself returned "solved" with first inputs off by up to 5.0 N (on 61 of 109
    solves, from the approach to the upright on). On the QR-factored least-distance form every first
    input is within 1e-5 of the reference (measured: 8.1e-7), with no reference fallback taken."""
    from pipeline.mpc.condensed import FALLBACK

    diff, roll = _swingup_replay(40, 100)
    assert len(diff) >= 100 and diff.max() <= 1e-5, (diff.max(), int(np.argmax(diff)))
    assert FALLBACK not in roll.status  # every DAQP answer passed its KKT check
    theta = (roll.x_next[-20:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(theta).max() < 0.05  # swung up and balanced: the near-upright QPs are covered


def test_the_generic_report_carries_a_datasets_sparse_gp(tmp_path):
    """The generic report (the cart-pole's): a dataset with sparse_gp gets its section and metrics,
    with gp_sparse in the closed loop beside the GP."""
    args = ["system=cartpole", f"paths.data={tmp_path}/data", f"paths.reports={tmp_path}/reports",
            "system.datasets.swingup.n=60", "system.datasets.swingup.cluster=agglomerative",
            "system.datasets.swingup.n_clusters=20", "system.datasets.swingup.sparse_gp=true", "model.restarts=1",
            "model.max_iter=20", "model.sparse_max_iter=3", "model.sparse_exact_check=30",
            "system.closed_loop.duration_s=0.5", "system.closed_loop.models=[gp_sparse,gp]"]
    for stage in ("collect", "cluster", "fit", "evaluate", "report"):
        run_cli(f"stage={stage}", *args, check=True, timeout=600)
    metrics = json.loads((tmp_path / "reports" / "cartpole" / "metrics.json").read_text())
    sparse = metrics["sparse_gp"]["swingup"]
    assert sparse["n_train"] == 60 and sparse["n_inducing"] == 20 and sparse["exact_check"]["points"] == 30
    assert set(sparse["closed_loop_one_step_error"]) == {"gp_sparse", "gp"}
    assert "## Sparse GP on dataset `swingup`" in (tmp_path / "reports" / "cartpole" / "report.md").read_text()


def test_the_recording_draws_the_plants_urdf(tmp_path):
    """The rerun recording's cart-pole is the URDF its plant loads: the cart slides by p, the pole turns by θ."""
    from test_recording import check_fixed_base_robot, system_config

    from pipeline.recording_scene import scene_for

    scene = scene_for(system_config("cartpole"), ("p", "p_dot", "theta", "theta_dot"))
    assert scene.robot.urdf_text == cartpole_urdf(0.5, 0.5, 0.5)
    check_fixed_base_robot(tmp_path, "cartpole", {"slider": "p", "hinge": "theta"})
