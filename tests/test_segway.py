"""The 7-D segway: analytic model, PyBullet plant, clustering, GP Jacobians, a balancing closed loop.

Ground truth: shared/reference/segway.md (model, parameters, check values). State
x = [X, Y, θ, v, θ̇, ψ, ψ̇], input u = [u_left, u_right].
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.cluster.hierarchy import fcluster, linkage

from conftest import central_jacobian, compose_config, fit_settings, segway, segway_params

from pipeline.clustering import reduce_transitions
from pipeline.dynamics import GPDynamics, SystemDynamics
from pipeline.errors import ConfigError

PSI_EQ = 0.1383244236150  # reference check value [rad]
T = 0.05  # control period [s]
X_, Y_, TH, V, THD, PSI, PSID = range(7)


def equilibrium(**kw) -> np.ndarray:
    """[0, 0, 0, 0, 0, ψ_eq, 0] with named coordinates changed (psi is *added* to ψ_eq)."""
    x = np.zeros(7)
    x[PSI] = PSI_EQ
    for name, value in kw.items():
        i = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot").index(name)
        x[i] += value
    return x


# ============================================================================================
# 1. Analytic model
# ============================================================================================
def reference_f(p: dict, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The reference's compact form, written independently in numpy (rows x (n, 7), u (n, 2))."""
    m_b, m_w, J_w, a2, c2 = p["m_b"], p["m_w"], p["J_w"], p["a2"], p["c2"]
    A2, B2, C2, K, r, L, g, b = p["A2"], p["B2"], p["C2"], p["K"], p["r"], p["L"], p["gravity"], p["b"]
    th, v, thd, psi, psid = x[:, 2], x[:, 3], x[:, 4], x[:, 5], x[:, 6]
    u1, u2 = u[:, 0], u[:, 1]
    c, s = np.cos(psi), np.sin(psi)
    p_, q = c2 * c - a2 * s, a2 * c + c2 * s
    tau = K * (u1 + u2) - 2 * b * (v - r * psid)
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        M = np.array([[m_b + 2 * m_w + 2 * J_w / r**2, m_b * p_[i]],
                      [m_b * p_[i], B2 + m_b * (a2**2 + c2**2)]])
        Dp = (C2 - A2 + m_b * (c2**2 - a2**2)) * s[i] * c[i] + a2 * c2 * m_b * math.cos(2 * psi[i])
        rhs = np.array([tau[i] / r + m_b * q[i] * (psid[i]**2 + thd[i]**2),
                        -tau[i] + m_b * g * q[i] + Dp * thd[i]**2])
        vdot, psidd = np.linalg.solve(M, rhs)
        Iz = (0.5 * L**2 * m_w + J_w * L**2 / (2 * r**2) + (C2 + m_b * a2**2) * c[i]**2
              + (A2 + m_b * c2**2) * s[i]**2 + 2 * a2 * c2 * m_b * s[i] * c[i])
        Gy = (A2 - C2 + 2 * m_b * (c2**2 - a2**2)) * s[i] * c[i] + 2 * a2 * c2 * m_b * math.cos(2 * psi[i])
        thdd = (K * L / (2 * r) * (u2[i] - u1[i]) - thd[i] * (Gy * psid[i] + m_b * q[i] * v[i])) / Iz
        out[i] = [v[i] * math.cos(th[i]), v[i] * math.sin(th[i]), thd[i], vdot, thdd, psid[i], psidd]
    return out


def test_psi_eq_check_value():
    s = segway()
    assert s.psi_eq == pytest.approx(0.1383244236150, abs=1e-12)
    assert math.tan(s.psi_eq) == pytest.approx(-s.a2 / s.c2, rel=1e-14)
    # ψ_eq is an equilibrium of the full model (q(ψ_eq) = 0), ψ = 0 is not
    # (ψ̈ = m_b g q(ψ_eq)/… carries m_b g × 1 ulp ≈ 1e-13 of round-off)
    np.testing.assert_allclose(s.f_numpy(equilibrium()[None], np.zeros((1, 2))), 0.0, rtol=0, atol=1e-12)


def test_drift_at_zero_state_check_values():
    xdot = segway().f_numpy(np.zeros((1, 7)), np.zeros((1, 2)))[0]
    assert xdot[V] == pytest.approx(0.3576, abs=5e-5)
    assert xdot[PSID] == pytest.approx(-2.5219, abs=5e-5)
    np.testing.assert_array_equal(xdot[[X_, Y_, TH, THD, PSI]], 0.0)


def test_f_matches_independent_reference_formulas():
    rng = np.random.default_rng(10)
    n = 40
    x = rng.uniform([-2, -2, -np.pi, -2, -2, -0.8, -3], [2, 2, np.pi, 2, 2, 0.8, 3], (n, 7))
    u = rng.uniform(-6, 6, (n, 2))
    np.testing.assert_allclose(segway().f_numpy(x, u), reference_f(segway_params(), x, u), rtol=1e-11, atol=1e-11)


def test_the_numpy_f_is_the_torch_f_and_gives_the_same_affine_model():
    """f_array (numpy, the complex step's path) against f (torch), real and complex, and the RK4
    affine model and step through either path, to rounding."""
    import torch

    model = segway()
    rng = np.random.default_rng(3)
    x, u = rng.normal(0, 0.5, (30, 7)), rng.normal(0, 2.0, (30, 2))
    np.testing.assert_allclose(model.f_array(x, u), model.f(torch.as_tensor(x), torch.as_tensor(u)).numpy(),
                               rtol=1e-14, atol=1e-14)
    z, w = x + 1e-3j * rng.normal(size=x.shape), u + 1e-3j * rng.normal(size=u.shape)
    np.testing.assert_allclose(model.f_array(z, w), model.f(torch.as_tensor(z), torch.as_tensor(w)).numpy(),
                               rtol=1e-13, atol=1e-14)
    through_torch = segway()
    through_torch.has_array_f = False
    for ours, ref in zip(model.discrete_affine(x, u, 0.05, 5), through_torch.discrete_affine(x, u, 0.05, 5)):
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(model.step_numpy(x, u, 0.05, 5), through_torch.step_numpy(x, u, 0.05, 5),
                               rtol=1e-13, atol=1e-14)


def test_linearisation_at_equilibrium_check_values():
    A, B = segway().continuous_jacobians(equilibrium()[None], np.zeros((1, 2)))
    A, B = A[0], B[0]
    A_ref = np.zeros((7, 7))
    A_ref[X_, V] = 1.0  # ∂Ẋ/∂v = cos θ at θ = 0
    A_ref[TH, THD] = 1.0
    A_ref[PSI, PSID] = 1.0
    A_ref[V, [V, PSI, PSID]] = [-0.38956, -2.63188, 0.07597]
    A_ref[PSID, [V, PSI, PSID]] = [1.05546, 18.38306, -0.20581]
    B_ref = np.zeros((7, 2))
    B_ref[V] = [0.20053, 0.20053]
    B_ref[PSID] = [-0.54331, -0.54331]
    B_ref[THD] = [-1.00318, 1.00318]
    # the reference gives 5 decimals: ±5e-6; every other entry is zero
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=5e-6)
    np.testing.assert_allclose(B, B_ref, rtol=0, atol=5e-6)
    np.testing.assert_allclose(A[A_ref == 0], 0.0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(B[B_ref == 0], 0.0, rtol=0, atol=1e-13)
    eig = np.linalg.eigvals(A)
    np.testing.assert_allclose(eig.imag, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.sort(eig.real), [-4.480, -0.237, 0, 0, 0, 0, 4.122], rtol=0, atol=5e-4)
    # unstable with time constant 0.24 s: ×1.23 per 0.05 s
    assert math.exp(np.max(eig.real) * T) == pytest.approx(1.23, abs=5e-3)


def test_planar_kinematics():
    rng = np.random.default_rng(11)
    x = rng.uniform([-3, -3, -np.pi, -2, -2, -0.5, -2], [3, 3, np.pi, 2, 2, 0.5, 2], (5, 7))
    u = rng.uniform(-3, 3, (5, 2))
    xdot = segway().f_numpy(x, u)
    np.testing.assert_allclose(xdot[:, X_], x[:, V] * np.cos(x[:, TH]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(xdot[:, Y_], x[:, V] * np.sin(x[:, TH]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(xdot[:, TH], x[:, THD])
    np.testing.assert_array_equal(xdot[:, PSI], x[:, PSID])


# ============================================================================================
# 2. PyBullet plant
# ============================================================================================
@pytest.fixture(scope="module")
def plant():
    from pipeline.plants.pybullet_segway import PyBulletSegway

    with PyBulletSegway(physics_dt=1e-3, **segway_params()) as p:
        yield p


def hold(plant, x0, u, steps, period=T):
    """Reset to x0, hold u for ``steps`` periods; the states after each period (steps, 7)."""
    plant.reset(np.asarray(x0, dtype=np.float64))
    return np.array([plant.step(np.asarray(u, dtype=np.float64), period) for _ in range(steps)])


@pytest.mark.parametrize("x", [
    [1.3, -0.7, 2.5, 0.4, 0.3, PSI_EQ + 0.05, -0.2],
    [-0.4, 2.1, -3.0, -0.6, -0.5, PSI_EQ - 0.1, 0.7],
    [0.0, 0.0, 4.0, 0.2, 1.1, -0.3, 1.5],  # heading beyond π: read back unwrapped
])
def test_plant_reset_then_state_reads_back(plant, x):
    plant.reset(np.array(x))
    np.testing.assert_allclose(plant.state(), x, rtol=0, atol=1e-9)  # measured: exact to ~1e-16
    assert not plant.body_touches_ground()


def test_plant_falls_without_control(plant):
    """u = 0 from ψ_eq + 0.05: falls forward; measured |ψ−ψ_eq| > 0.5 at 0.75 s, body on ground at 1.05 s."""
    x0 = equilibrium(psi=0.05)
    plant.reset(x0)
    t_past, t_touch, psi_past = None, None, None
    for k in range(1, 61):  # 3 s
        x = plant.step(np.zeros(2), T)
        if t_past is None and abs(x[PSI] - PSI_EQ) > 0.5:
            t_past, psi_past = k * T, x[PSI] - PSI_EQ
        if plant.body_touches_ground():
            t_touch = k * T
            break
    assert t_past is not None and t_touch is not None
    assert psi_past > 0  # forward: the way it leaned
    assert t_past < t_touch
    # the analytic model from the same state passes 0.5 rad at 0.73 s (RK4, 10 ms resolution)
    model = SystemDynamics(segway(), 0.01, 10)
    xm, t_model = x0[None], None
    for k in range(1, 301):
        xm = model.predict(xm, np.zeros((1, 2)))
        if abs(xm[0, PSI] - PSI_EQ) > 0.5:
            t_model = k * 0.01
            break
    assert t_model == pytest.approx(0.73, abs=0.011)
    assert t_past == pytest.approx(t_model, abs=0.1)


# Contact settling after a reset makes the build yaw and drift sideways a little whatever
# the command (measured at θ = 0 and π/2: Δθ = −1.7e-6, sideways 4.5e-7 after 0.2 s at u = 0 and
# at u = ±1; the wheels start exactly touching the plane and sink ~1e-5 m). The command's own
# effect is the difference to the u = 0 run (measured ≤ 5.8e-8 rad, ≤ 2.9e-8 m sideways); a
# swapped or sign-flipped wheel turns it by ~0.04 rad in the same time. At headings off the
# world axes PyBullet's default cone friction adds a heading-dependent yaw jitter (measured
# Δθ = −2.9e-4 in 0.2 s at θ = 0.8, u = −1; 2.8e-7 with enableConeFriction=0), so the headings
# here are axis-aligned.
@pytest.mark.parametrize("theta", [0.0, math.pi / 2])
@pytest.mark.parametrize("w", [1.0, -1.0])
def test_plant_symmetric_commands_drive_straight(plant, theta, w):
    x0 = equilibrium(theta=theta)
    heading = np.array([math.cos(theta), math.sin(theta)])
    lateral = np.array([-math.sin(theta), math.cos(theta)])
    base = hold(plant, x0, [0.0, 0.0], 4)[-1]
    x = hold(plant, x0, [w, w], 4)[-1]
    assert abs(x[TH] - base[TH]) < 1e-6
    assert abs((x[:2] - base[:2]) @ lateral) < 1e-6
    assert abs(x[TH] - theta) < 1e-5
    assert abs((x[:2] - x0[:2]) @ lateral) < 1e-6
    # and it drives: forward along the heading for w > 0 (measured |ΔX| = 0.008 m, |v| = 0.079 m/s)
    assert np.sign((x[:2] - x0[:2]) @ heading) == np.sign(w)
    assert np.sign(x[V]) == np.sign(w) and abs(x[V]) > 0.05


def test_plant_balanced_by_symmetric_feedback_keeps_heading(plant):
    """1 s under pitch-plane feedback u_l = u_r from ψ_eq + 0.05 at θ = 0.

    Measured: max |Δθ| = 1.2e-5 (the settling yaw of the comment above, integrated over 1 s),
    max |ΔY| = 3.9e-7; |ψ − ψ_eq| = 0.010 at the end.
    """
    A, B, _ = SystemDynamics(segway(), T).affine(equilibrium()[None], np.zeros((1, 2)))
    idx = [X_, V, PSI, PSID]
    Ar, Br = A[0][np.ix_(idx, idx)], B[0][idx].sum(1, keepdims=True)  # common mode w = u_l = u_r
    P = scipy.linalg.solve_discrete_are(Ar, Br, np.diag([1.0, 1.0, 10.0, 1.0]), np.eye(1))
    K = np.linalg.solve(np.eye(1) + Br.T @ P @ Br, Br.T @ P @ Ar)
    x0 = equilibrium(psi=0.05)
    plant.reset(x0)
    x, traj = plant.state(), []
    for _ in range(20):
        w = float((-K @ (x - equilibrium())[idx])[0])
        x = plant.step(np.array([w, w]), T)
        traj.append(x)
    traj = np.array(traj)
    assert np.abs(traj[:, TH]).max() < 5e-5
    assert np.abs(traj[:, Y_]).max() < 1e-6
    assert abs(traj[-1, PSI] - PSI_EQ) < 0.03
    assert not plant.body_touches_ground()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_plant_antisymmetric_commands_turn_as_the_model_predicts(plant, sign):
    """u_r > u_l turns left (θ̇ > 0). Measured after 0.2 s at |u| = 1: θ̇ = ±0.370 rad/s, model
    ±0.401 (the build's extra wheel yaw inertia and per-wheel friction, see the comparison test)."""
    u = np.array([-sign, sign])
    x = hold(plant, equilibrium(), u, 4)[-1]
    model_thdd = segway().f_numpy(equilibrium()[None], u[None])[0, THD]
    assert np.sign(model_thdd) == sign
    assert np.sign(x[THD]) == sign and np.sign(x[TH]) == sign
    assert x[THD] == pytest.approx(model_thdd * 0.2, rel=0.15)
    # a pure turn: no forward motion, no pitching (measured |v| 1.2e-4, |Δψ| 4.2e-5)
    assert abs(x[V]) < 2e-3 and abs(x[PSI] - PSI_EQ) < 1e-3


def discrete_lqr():
    """Discrete LQR on [X, θ, v, θ̇, ψ, ψ̇] (Y is uncontrollable at rest) for the RK4 map at T."""
    A, B, _ = SystemDynamics(segway(), T).affine(equilibrium()[None], np.zeros((1, 2)))
    idx = [X_, TH, V, THD, PSI, PSID]
    Ar, Br = A[0][np.ix_(idx, idx)], B[0][idx]
    R = np.eye(2)
    P = scipy.linalg.solve_discrete_are(Ar, Br, np.diag([1.0, 1.0, 1.0, 1.0, 10.0, 1.0]), R)
    K = np.linalg.solve(R + Br.T @ P @ Br, Br.T @ P @ Ar)
    return K, idx, np.abs(np.linalg.eigvals(Ar - Br @ K)).max()


@pytest.mark.parametrize("x0", [equilibrium(psi=0.05), equilibrium(psi=-0.08, psi_dot=0.2, theta=0.3)])
def test_plant_balanced_by_discrete_lqr(plant, x0):
    """5 s of LQR from a pitch perturbation. Measured (the two cases): max |ψ − ψ_eq| 0.049, 0.070;
    at 5 s 4.3e-4, 1.3e-4; θ 1.5e-5, 0.013 (from 0.3); |v|, |θ̇|, |ψ̇| ≤ 0.021; max |u| 1.8."""
    K, idx, rho = discrete_lqr()
    assert rho < 0.99  # the design is stable on the model (measured 0.984)
    plant.reset(x0)
    x, traj = plant.state(), []
    for _ in range(100):
        x = plant.step(-K @ (x - equilibrium())[idx], T)
        assert not plant.body_touches_ground()
        traj.append(x)
    traj = np.array(traj)
    assert np.abs(traj[:, PSI] - PSI_EQ).max() < 0.1
    assert abs(traj[-1, PSI] - PSI_EQ) < 0.01
    assert abs(traj[-1, TH]) < abs(x0[TH]) / 2 + 1e-3  # the heading is regulated too
    assert np.abs(traj[-1, [V, THD, PSID]]).max() < 0.05


def build_like_segway():
    """The reference model plus the two yaw terms the PyBullet build has and the model lacks:
    the wheels' transverse inertia (2 · J_w/2 about z) and the viscous friction b acting on each
    wheel's own speed, whose differential part is a yaw damping torque b·L²/(2r)·θ̇."""
    import torch

    from pipeline.systems import Segway

    class BuildLike(Segway):
        def f(self, x, u):
            out = super().f(x, u)
            c, s = torch.cos(x[..., 5]), torch.sin(x[..., 5])
            i_z = (0.5 * self.L**2 * self.m_w + self.J_w * self.L**2 / (2 * self.r**2)
                   + (self.C2 + self.m_b * self.a2**2) * c**2 + (self.A2 + self.m_b * self.c2**2) * s**2
                   + 2 * self.a2 * self.c2 * self.m_b * s * c)
            damping = self.b * self.L**2 / (2 * self.r) * x[..., 4]
            thdd = (out[..., 4] * i_z - damping) / (i_z + self.J_w)
            return torch.cat([out[..., :4], thdd[..., None], out[..., 5:]], dim=-1)

    return BuildLike(**segway_params())


# (perturbation from equilibrium, input): pitch-plane cases (θ̇ = 0, u_l = u_r) and yawing ones.
PITCH_PLANE = [
    ({"psi": 0.05}, [0.0, 0.0]),
    ({"v": 0.2, "psi": -0.03, "psi_dot": 0.1}, [0.5, 0.5]),
    ({}, [1.0, 1.0]),
    ({"v": -0.1, "psi": 0.02, "psi_dot": -0.2}, [-0.4, -0.4]),
]
YAWING = [
    ({"X": 0.5, "Y": -0.3, "theta": 0.7, "v": 0.1, "theta_dot": 0.2, "psi": 0.02, "psi_dot": -0.1}, [0.3, -0.2]),
    ({"theta": -1.2, "v": -0.2, "theta_dot": -0.3, "psi": -0.04, "psi_dot": 0.2}, [-0.5, 0.4]),
    ({}, [-1.0, 1.0]),
]


def test_plant_matches_model_one_step_near_equilibrium(plant):
    """One 0.05 s hold from small perturbations, PyBullet against the reference model's RK4.

    Measured |PyBullet − model| (max over the cases below):
    - pitch-plane cases, all 7 coordinates: 9.6e-5 (ψ̇; ψ 2.7e-5), while the state moves ≥ 0.03
      in the step. It is PyBullet's first-order integration error (halves with physics_dt, see
      the next test); tolerance 3e-4.
    - yawing cases: θ̇ differs by up to 5.4e-3 (the pure turn: 4.5e-3 of a 0.100 rad/s change)
      because the build has extra yaw inertia J_w and a yaw damping b·L²/(2r) = 0.79 N·m·s the
      model lacks (see build_like_segway); with those two terms added the θ̇ gap is 4.3e-4 and θ's
      4.5e-5. The other coordinates agree to 3.9e-4 (ψ̇, from the yaw–pitch coupling terms that
      the reference says are not energy-consistent) and 6e-5 (v). Tolerances: 1e-3, θ̇ 1e-2.
    """
    model = SystemDynamics(segway(), T, substeps=50)
    build = SystemDynamics(build_like_segway(), T, substeps=50)
    for kind, cases in (("pitch", PITCH_PLANE), ("yaw", YAWING)):
        for perturbation, u in cases:
            x0, u = equilibrium(**perturbation), np.array(u)
            plant.reset(x0)
            x_pb = plant.step(u, T)
            x_model = model.predict(x0, u)[0]
            assert np.abs(x_model - x0).max() > 0.02  # the step moves the state (≥ 0.025 measured)
            if kind == "pitch":
                np.testing.assert_allclose(x_pb, x_model, rtol=0, atol=3e-4)
            else:
                others = [X_, Y_, TH, V, PSI, PSID]
                np.testing.assert_allclose(x_pb[others], x_model[others], rtol=0, atol=1e-3)
                assert abs(x_pb[THD] - x_model[THD]) < 1e-2
                x_build = build.predict(x0, u)[0]
                assert abs(x_pb[TH] - x_build[TH]) < 1e-4
                assert abs(x_pb[THD] - x_build[THD]) < 1e-3


def test_plant_pitch_plane_mismatch_is_first_order_in_physics_dt():
    """Without yaw the build is the model: halving physics_dt halves the gap (measured 2.10)."""
    from pipeline.plants.pybullet_segway import PyBulletSegway

    model = SystemDynamics(segway(), T, substeps=50)
    errors = []
    for dt in (1e-3, 5e-4):
        with PyBulletSegway(physics_dt=dt, **segway_params()) as p:
            gap = 0.0
            for perturbation, u in PITCH_PLANE:
                x0, u = equilibrium(**perturbation), np.array(u)
                p.reset(x0)
                gap = max(gap, np.abs(p.step(u, T) - model.predict(x0, u)[0]).max())
            errors.append(gap)
    assert 1.7 < errors[0] / errors[1] < 2.4


# ============================================================================================
# 3. Clustering
# ============================================================================================
def _transitions(n: int, seed: int):
    rng = np.random.default_rng(seed)
    x = equilibrium() + rng.uniform([-1, -1, -np.pi, -0.5, -0.5, -0.1, -0.5], [1, 1, np.pi, 0.5, 0.5, 0.1, 0.5],
                                    (n, 7))
    u = rng.uniform(-2, 2, (n, 2))
    return x, u, SystemDynamics(segway(), T, substeps=5).predict(x, u)


def _standardised(x, u, x_next):
    z = np.hstack([x, u, x_next - x])
    sd = z.std(axis=0)
    return (z - z.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


@pytest.mark.parametrize("k", [1, 7, 25, 60])
def test_agglomerative_keeps_k_real_rows_nearest_their_centroids(k):
    x, u, x_next = _transitions(120, seed=20)
    keep = reduce_transitions(x, u, x_next, "agglomerative", k)
    assert keep.shape == (k,) and np.issubdtype(keep.dtype, np.integer)
    assert len(np.unique(keep)) == k and np.all(np.diff(keep) > 0)  # distinct, ascending
    assert keep.min() >= 0 and keep.max() < 120
    # independent: Ward on the standardised [x, u, Δx], cut into k clusters, nearest member
    z = _standardised(x, u, x_next)
    labels = fcluster(linkage(z, method="ward"), t=k, criterion="maxclust")
    assert len(np.unique(labels)) == k
    expected = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        d = ((z[members] - z[members].mean(0)) ** 2).sum(1)
        expected.append(members[np.argmin(d)])
    np.testing.assert_array_equal(keep, np.sort(expected))
    assert set(labels[keep]) == set(labels)  # one kept row per cluster


def test_agglomerative_on_separated_blobs_keeps_each_blob_centre():
    """5 tight, far-apart blobs of transitions (a constant input column: zero spread): each blob
    is a cluster, and the kept row is the blob's member nearest its mean, found without scipy."""
    rng = np.random.default_rng(21)
    centres = rng.uniform(-5, 5, (5, 7))
    labels = np.repeat(np.arange(5), 12)
    rng.shuffle(labels)
    x = centres[labels] + 0.01 * rng.standard_normal((60, 7))
    u = np.zeros((60, 2))
    x_next = x + 0.1 * centres[labels][:, ::-1] + 0.01 * rng.standard_normal((60, 7))
    keep = reduce_transitions(x, u, x_next, "agglomerative", 5)
    z = _standardised(x, u, x_next)
    assert np.isfinite(z).all()
    expected = []
    for b in range(5):
        members = np.flatnonzero(labels == b)
        expected.append(members[np.argmin(np.linalg.norm(z[members] - z[members].mean(0), axis=1))])
    np.testing.assert_array_equal(keep, np.sort(expected))


def test_passthrough_and_bad_settings():
    x, u, x_next = _transitions(30, seed=22)
    np.testing.assert_array_equal(reduce_transitions(x, u, x_next, "passthrough", None), np.arange(30))
    np.testing.assert_array_equal(reduce_transitions(x, u, x_next, "passthrough", 5), np.arange(30))
    np.testing.assert_array_equal(reduce_transitions(x, u, x_next, "agglomerative", 30), np.arange(30))
    for bad in (None, 0, -3, 31):
        with pytest.raises(ConfigError, match="n_clusters"):
            reduce_transitions(x, u, x_next, "agglomerative", bad)
    with pytest.raises(ConfigError, match="unknown cluster method"):
        reduce_transitions(x, u, x_next, "kmeans", 5)


# ============================================================================================
# 4. Segway GP: Jacobians of the learned model with planar kinematics
# ============================================================================================
GP_INPUTS = ["theta", "v", "theta_dot", "psi", "psi_dot", "u_left", "u_right"]
GP_OUTPUTS = ["theta", "v", "theta_dot", "psi", "psi_dot"]


@pytest.fixture(scope="module")
def segway_gp():
    """A GP on 80 analytic transitions of 0.05 s near equilibrium; theta periodic, the rest RBF."""
    from pipeline.gp.fit import fit_gps
    from pipeline.gp.posterior import GPPosterior
    from pipeline.gp.layout import input_index, output_layout

    system = segway()
    out_idx, kin = output_layout(system, GP_OUTPUTS)
    in_idx = input_index(system, GP_INPUTS)
    assert out_idx == [2, 3, 4, 5, 6] and kin == (0, 1, 2, 3) and in_idx == [2, 3, 4, 5, 6, 7, 8]
    x, u, x_next = _transitions(80, seed=30)
    x_next = SystemDynamics(system, T).predict(x, u)
    s = np.hstack([x, u])[:, in_idx]
    y = (x_next - x)[:, out_idx]
    hypers, y_mean, y_std, _ = fit_gps(s, y, [0], [1, 2, 3, 4, 5, 6], fit_settings(restarts=1, max_iter=100))
    posterior = GPPosterior(s, y, hypers, y_mean, y_std)
    with pytest.raises(ValueError, match="neither learned nor planar"):
        GPDynamics(posterior, in_idx, 7, 2, T, output_index=out_idx)
    return GPDynamics(posterior, in_idx, 7, 2, T, output_index=out_idx, kinematics=kin)


def _gp_points(n=6, seed=31):
    x, u, _ = _transitions(n, seed)
    return x, u


def test_segway_gp_affine_against_finite_differences(segway_gp):
    """A, B of all 7 rows (X, Y by the chain rule) against Richardson-extrapolated central
    differences of predict(), (4 D(h/2) − D(h)) / 3 at h = 0.02.

    The fit is nearly linear here (lengthscales up to 1e6, outputscales up to 4e5), so predict()
    carries ~1e-7 of round-off, and which point of that likelihood ridge the fit ends on moves with
    the last digits (the fit engine, the CPU's kernels): a plain central difference at eps = 1e-3
    was off by 5e-6 on one such fit and 7e-5 on another. Extrapolated at h = 0.02 the truncation
    error is O(h⁴) and the round-off ~1e-7 / h: measured 1.0e-5 and 5e-6 on the second fit.
    Tolerance 3e-5; a wrong midpoint factor in the X/Y rows would be off by ~6e-4.
    """
    x, u = _gp_points()
    A, B, _ = segway_gp.affine(x, u)
    h = 0.02

    def richardson(fn, z):
        return (4 * central_jacobian(fn, z, h / 2) - central_jacobian(fn, z, h)) / 3

    A_fd = richardson(lambda xx: segway_gp.predict(xx, u), x)
    B_fd = richardson(lambda uu: segway_gp.predict(x, uu), u)
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=3e-5)
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=3e-5)
    # the X, Y rows really depend on θ, v, θ̇ and the inputs (the test is not trivially zero there)
    assert np.abs(A[:, [X_, Y_]][:, :, [TH, V]]).max() > 1e-2
    assert np.abs(B[:, [X_, Y_]]).max() > 1e-4
    # X, Y are not GP inputs: zero columns in the learned rows, identity in their own rows
    np.testing.assert_array_equal(A[:, 2:, :2], 0.0)
    np.testing.assert_array_equal(A[:, :2, :2], np.broadcast_to(np.eye(2), (len(x), 2, 2)))


def test_segway_gp_planar_rows_are_midpoint_kinematics(segway_gp):
    x, u = _gp_points()
    x_next = segway_gp.predict(x, u)
    d_th, d_v = x_next[:, TH] - x[:, TH], x_next[:, V] - x[:, V]
    th_m, v_m = x[:, TH] + d_th / 2, x[:, V] + d_v / 2
    np.testing.assert_allclose(x_next[:, X_], x[:, X_] + T * v_m * np.cos(th_m), rtol=0, atol=1e-14)
    np.testing.assert_allclose(x_next[:, Y_], x[:, Y_] + T * v_m * np.sin(th_m), rtol=0, atol=1e-14)
    # the learned rows are x + the GP posterior mean at s = [x; u][input_index]. This fit is
    # nearly linear (outputscales up to 2e5, |α| up to 5e3), so an evaluation carries ~1e-8 of
    # round-off that depends on the arithmetic: GPDynamics' batched evaluator and the posterior's
    # own mean differ by 7.9e-9 (mean) and 2e-11 (Jacobian), measured.
    s = np.hstack([x, u])[:, segway_gp.input_index]
    m, jac = segway_gp.posterior.mean_and_jacobian(s)
    np.testing.assert_allclose(x_next[:, 2:], x[:, 2:] + m, rtol=0, atol=1e-7)
    A, B, _ = segway_gp.affine(x, u)
    J = np.concatenate([A, B], axis=2)  # ∂x⁺/∂[x; u] (n, 7, 9)
    np.testing.assert_allclose(J[:, 2:, 2:], np.eye(5, 7) + jac, rtol=0, atol=1e-8)
    # the X, Y rows by the chain rule from the model's own θ⁺, v⁺ rows: θ_m = (θ + θ⁺)/2, …
    d_thm = 0.5 * (J[:, TH] + np.eye(9)[TH])
    d_vm = 0.5 * (J[:, V] + np.eye(9)[V])
    jx = np.eye(9)[X_] + T * (np.cos(th_m)[:, None] * d_vm - (v_m * np.sin(th_m))[:, None] * d_thm)
    jy = np.eye(9)[Y_] + T * (np.sin(th_m)[:, None] * d_vm + (v_m * np.cos(th_m))[:, None] * d_thm)
    np.testing.assert_allclose(J[:, X_], jx, rtol=0, atol=1e-14)
    np.testing.assert_allclose(J[:, Y_], jy, rtol=0, atol=1e-14)


def test_segway_gp_affine_reproduces_prediction_and_learned_the_model(segway_gp):
    x, u = _gp_points()
    A, B, C = segway_gp.affine(x, u)
    x_next = segway_gp.predict(x, u)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C, x_next,
                               rtol=0, atol=1e-12)
    # it learned the dynamics (measured: prediction error ≤ 7.3e-3 (θ̇), Jacobian error ≤ 0.04)
    true = SystemDynamics(segway(), T)
    np.testing.assert_allclose(x_next, true.predict(x, u), rtol=0, atol=2e-2)
    A_true, B_true, _ = true.affine(x, u)
    np.testing.assert_allclose(A, A_true, rtol=0, atol=0.1)
    np.testing.assert_allclose(B, B_true, rtol=0, atol=0.01)


# ============================================================================================
# 5. Closed loop: the nominal LTV-MPC balances the PyBullet segway
# ============================================================================================
def _hold_origin_overrides(*extra):
    # one goal at the origin that is never "reached" (radius 0): the task holds (0, 0) and
    # detects falls (|ψ − ψ_eq| > fall_pitch_limit, or the body on the ground)
    return ["system=segway_sim", "system.closed_loop.goals=[[0.0,0.0]]", "system.closed_loop.goal_radius=0.0",
            *extra]


def test_nominal_mpc_balances_pybullet_segway():
    """N = 20 (the configured 40 cold-starts badly, see below), 3 s from ψ_eq + 0.05.

    Measured: no fall, |ψ − ψ_eq| = 0.0052 at the end, max |X| = 0.052 m, max |u| = 2.6, ~2.5 s.
    """
    from pipeline.closed_loop import run_closed_loop
    from pipeline.plants.pybullet_segway import PyBulletSegway
    from stages import factories

    with compose_config(_hold_origin_overrides("mpc.horizon=20")) as cfg:
        plant = factories.make_plant(cfg)
        assert isinstance(plant, PyBulletSegway) and plant.physics_dt == 1e-3
        controller = factories.make_controller(cfg, factories.analytic_dynamics(cfg, T))
        task = factories.make_task(cfg)
        x0 = np.array(cfg.system.closed_loop.x0, dtype=np.float64)
        assert x0[PSI] == pytest.approx(PSI_EQ, abs=1e-12)
        x0[PSI] += 0.05
        with plant:
            roll = run_closed_loop(plant, controller, x0, T, 60, task=task)
    assert not roll.fell and len(roll.x) == 60
    assert set(roll.status) == {"solved"}
    np.testing.assert_allclose(roll.x_ref[:, :2], 0.0)
    assert abs(roll.x_next[-1, PSI] - PSI_EQ) < 0.02
    assert np.abs(roll.x_next[:, PSI] - PSI_EQ).max() < 0.06
    assert np.abs(roll.x_next[:, [X_, Y_]]).max() < 0.5
    assert np.abs(roll.u).max() <= 6.0 + 1e-9


def _analytic_loop(horizon: int, warm: bool, d_psi: float = 0.01):
    from pipeline.closed_loop import run_closed_loop
    from stages import factories

    with compose_config(_hold_origin_overrides(f"mpc.horizon={horizon}", "system.plant=analytic")) as cfg:
        plant = factories.make_plant(cfg)
        controller = factories.make_controller(cfg, factories.analytic_dynamics(cfg, T))
        task = factories.make_task(cfg)
    x0 = equilibrium(psi=d_psi)
    if not warm:
        return run_closed_loop(plant, controller, x0, T, 60, task=task).x_next
    controller.reset()
    for _ in range(3):  # a plan from holding the equilibrium, then the perturbation
        controller.step(equilibrium())
    plant.reset(x0)
    x, traj = plant.state(), []
    for _ in range(60):
        x = plant.step(controller.step(x).u, T)
        traj.append(x)
    return np.array(traj)


def test_configured_mpc_cold_start_balances_small_perturbation():
    """Regression: a cold start once linearised along the zero-input rollout, which for N = 40
    (2 s) falls through radians; the plan never recovered (|ψ − ψ_eq| = 0.92 at 3 s)."""
    traj = _analytic_loop(40, warm=False)
    assert np.abs(traj[:, PSI] - PSI_EQ).max() < 0.1


def test_configured_mpc_warm_started_balances_small_perturbation():
    """The same N = 40 controller on the analytic plant, its plan warmed at the equilibrium:
    balances (measured max |ψ − ψ_eq| = 0.0098, 0.0011 at 3 s) — the model and QP are fine."""
    traj = _analytic_loop(40, warm=True)
    assert np.abs(traj[:, PSI] - PSI_EQ).max() < 0.02
    assert abs(traj[-1, PSI] - PSI_EQ) < 5e-3
