"""The segway's robustness options (payload, actuation delay, pushes) and the noisy-sensor twin.

Ground truth: shared/reference/segway.md (parameters); x = [X, Y, θ, v, θ̇, ψ, ψ̇],
u = [u_left, u_right]. Physics at 1 kHz, control period 0.05 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from conftest import segway, segway_params

from pipeline.dynamics import SystemDynamics
from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.pybullet_segway import PyBulletSegway
from pipeline.plants.twin import NoisySensor

PSI_EQ = 0.1383244236150  # reference check value [rad]
T = 0.05
DT = 1e-3
X_, Y_, TH, V, THD, PSI, PSID = range(7)
P = segway_params()
M_TOTAL = P["m_b"] + 2 * P["m_w"]  # 49.768 kg


def build(**kw) -> PyBulletSegway:
    return PyBulletSegway(physics_dt=DT, **P, **kw)


def eq(psi: float = PSI_EQ, **kw) -> np.ndarray:
    x = np.zeros(7)
    x[PSI] = psi
    for name, value in kw.items():
        x[("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot").index(name)] = value
    return x


def combined_pitch_eq(m_p: float, offset) -> float:
    """tan ψ = −a/c for the body + payload COM (a, ·, c) in the body frame: the pitch at which
    gravity exerts no torque about the axle."""
    m_b = P["m_b"]
    a = (m_b * P["a2"] + m_p * offset[0]) / (m_b + m_p)
    c = (m_b * P["c2"] + m_p * offset[2]) / (m_b + m_p)
    return math.atan2(-a, c)


# ============================================================================================
# Defaults: the build is the one without the options
# ============================================================================================
def test_default_build_unchanged_by_explicit_off_options():
    """20 holds of 0.05 s with varying inputs from a perturbed state: the build given every new
    option at its "off" value and the build given none agree bit for bit (and so does the
    build's structure: two joints, the wheels at indices 0 and 1)."""
    rng = np.random.default_rng(3)
    us = rng.uniform(-2, 2, (20, 2))
    x0 = eq(PSI_EQ + 0.04, v=0.1, theta_dot=0.2, psi_dot=-0.1)
    trajs = []
    with build() as a, build(payload_mass=0.0, payload_offset=(0.0, 0.0, 0.0), payload_swing=False,
                             payload_arm=0.0, actuation_delay=0.0) as b:
        for plant in (a, b):
            assert plant._wheels == (0, 1) and plant._client.getNumJoints(plant._body) == 2
            assert plant.total_mass() == pytest.approx(M_TOTAL, rel=1e-12)
            plant.reset(x0)
            trajs.append(np.array([plant.step(u, T) for u in us]))
    np.testing.assert_array_equal(trajs[0], trajs[1])
    assert np.abs(trajs[0] - x0).max() > 0.05  # it moved


# ============================================================================================
# Payload
# ============================================================================================
def _pitch_rate_after(plant, psi: float, hold: float = 0.01) -> float:
    plant.reset(eq(psi))
    return plant.step(np.zeros(2), hold)[PSID]


def _static_pitch(plant, guess: float) -> float:
    """The pitch where the body, released at rest with u = 0, does not start to pitch: the zero of
    ψ̇(10 ms) by the secant method (ψ̇ ∝ the gravity torque about the axle: at rest the wheel
    joints pass no torque)."""
    lo, hi = guess - 0.02, guess + 0.02
    f_lo, f_hi = _pitch_rate_after(plant, lo), _pitch_rate_after(plant, hi)
    for _ in range(4):
        lo, f_lo, hi = hi, f_hi, hi - f_hi * (hi - lo) / (f_hi - f_lo)
        f_hi = _pitch_rate_after(plant, hi)
    return hi


def test_fixed_payload_shifts_static_pitch_as_the_com_predicts():
    """2 kg at (0.1, 0.15, 0.3) m: the combined COM predicts ψ_eq' = 0.10373 rad, a shift of
    −0.0346 rad (backward: the weight is forward of the axle). Measured: the build's static pitch
    is within 5e-8 of it; the default build's is within 1e-5 of ψ_eq (contact settling in the first
    ms). Tolerance 1e-4 rad, 0.3 % of the shift. The mass adds to the multibody: 51.768 kg."""
    offset = (0.1, 0.15, 0.3)
    predicted = combined_pitch_eq(2.0, offset)
    assert predicted - PSI_EQ == pytest.approx(-0.0346, abs=1e-4)
    with build(payload_mass=2.0, payload_offset=offset) as plant:
        assert plant.total_mass() == pytest.approx(M_TOTAL + 2.0, rel=1e-12)
        assert plant._wheels == (0, 1)
        assert abs(_static_pitch(plant, PSI_EQ) - predicted) < 1e-4
        # released at the unloaded equilibrium ψ_eq > ψ_eq', the combined COM is ahead of the
        # axle: it starts to fall forward (measured ψ̇ = 6.7e-3 rad/s after 10 ms)
        assert _pitch_rate_after(plant, PSI_EQ) > 1e-3
        # reset reads back exactly as without a payload
        x = eq(PSI_EQ + 0.05, X=0.3, theta=0.4, v=0.2, psi_dot=0.1)
        plant.reset(x)
        np.testing.assert_allclose(plant.state(), x, rtol=0, atol=1e-12)
    with build() as plant:
        assert abs(_static_pitch(plant, PSI_EQ) - PSI_EQ) < 1e-4


def _lqr():
    """Discrete LQR on [X, θ, v, θ̇, ψ, ψ̇] for the reference model's RK4 map at T (no payload);
    a stiff position weight so that it settles within a few seconds (spectral radius 0.952)."""
    A, B, _ = SystemDynamics(segway(), T).affine(eq()[None], np.zeros((1, 2)))
    idx = [X_, TH, V, THD, PSI, PSID]
    Ar, Br = A[0][np.ix_(idx, idx)], B[0][idx]
    Pm = scipy.linalg.solve_discrete_are(Ar, Br, np.diag([100.0, 1.0, 10.0, 1.0, 10.0, 1.0]), np.eye(2))
    return np.linalg.solve(np.eye(2) + Br.T @ Pm @ Br, Br.T @ Pm @ Ar), idx


def test_lqr_balances_the_loaded_segway_at_the_shifted_pitch():
    """The payload-blind LQR (target ψ_eq, X = 0) can hold the loaded build still only at ψ_eq'
    (zero gravity torque at rest, so u = 0), paying with the X offset that makes u = −K(x − x_eq)
    vanish: ΔX = −(K_ψ/K_X)(ψ_eq' − ψ_eq) = 0.296 m. Measured after 10 s: ψ − ψ_eq' = −2e-6,
    X within 1e-4 of that offset, |u| < 1e-4. Tolerances: 1e-4 rad on ψ, 1 % on X."""
    K, idx = _lqr()
    offset = (0.1, 0.15, 0.3)
    predicted = combined_pitch_eq(2.0, offset)
    k_x, k_psi = K[:, 0].sum(), K[:, 4].sum()
    x_offset = -k_psi / k_x * (predicted - PSI_EQ)
    with build(payload_mass=2.0, payload_offset=offset) as plant:
        plant.reset(eq())
        x = plant.state()
        for _ in range(200):
            u = -K @ (x - eq())[idx]
            x = plant.step(u, T)
            assert not plant.body_touches_ground()
    assert abs(x[PSI] - predicted) < 1e-4
    assert x_offset == pytest.approx(0.296, abs=1e-3)
    assert x[X_] == pytest.approx(x_offset, rel=0.01)
    assert np.abs(u).max() < 1e-3 and abs(x[V]) < 1e-3


def test_swinging_payload_hangs_swings_and_adds_its_mass():
    """4 kg on a 0.3 m arm from a pivot 0.5 m above the axle. reset() hangs it straight down,
    at rest in the world (q = −ψ, q̇ = −ψ̇); the mass sits 0.3 m below the pivot. A push of
    ±20 N·s at the body leaves the mass behind: the arm's world angle q + ψ (positive = mass
    backward) moves by ±0.234 rad in 0.3 s relative to the unpushed run (measured; that one
    drifts to +0.031 as the loaded body sags forward), mirror-symmetric to 1.5e-3 rad."""
    pivot = np.array([0.0, 0.0, 0.5])
    with build(payload_mass=4.0, payload_offset=tuple(pivot), payload_swing=True, payload_arm=0.3) as plant:
        assert plant.total_mass() == pytest.approx(M_TOTAL + 4.0, rel=1e-12)
        assert plant._wheels == (0, 1) and plant._payload == 2
        x0 = eq(PSI_EQ, theta=0.5, psi_dot=0.3)
        plant.reset(x0)
        np.testing.assert_allclose(plant.state(), x0, rtol=0, atol=1e-12)
        q, q_dot = plant.swing_angle()
        assert q == pytest.approx(-PSI_EQ, abs=1e-12) and q_dot == pytest.approx(-0.3, abs=1e-12)
        cl, body = plant._client, plant._body
        com_payload = np.asarray(cl.getLinkState(body, plant._payload, computeForwardKinematics=1)[0])
        base_pos, quat = cl.getBasePositionAndOrientation(body)
        R = np.array(cl.getMatrixFromQuaternion(quat)).reshape(3, 3)
        pivot_world = np.asarray(base_pos) + R @ (pivot - plant._com_offset)
        np.testing.assert_allclose(com_payload - pivot_world, [0.0, 0.0, -0.3], rtol=0, atol=1e-9)

        def world_angle_after(impulse):
            plant.reset(eq())
            if impulse:
                plant.push(impulse, 0.1)
            angles = []
            for _ in range(6):
                x = plant.step(np.zeros(2), T)
                angles.append(plant.swing_angle()[0] + x[PSI])
            return np.array(angles)

        free = world_angle_after(0.0)
        pushed = world_angle_after(20.0)
        back = world_angle_after(-20.0)
    assert np.abs(free).max() < 0.05
    # it swings, the way the pivot's motion leaves it behind, and the response is odd in J
    assert (pushed - free).max() > 0.2 and (back - free).min() < -0.2
    assert np.abs((pushed - free) + (back - free)).max() < 0.02


def test_payload_on_the_ground_counts_as_a_fall():
    """A fixed 1 kg payload 0.6 m ahead of the axle: at ψ = 0.3 its sphere (radius 0.05 m) is
    3 cm into the ground, the body box 0.4 m above it. body_touches_ground() reports it; the
    plain build at the same pitch touches nothing."""
    with build(payload_mass=1.0, payload_offset=(0.6, 0.0, 0.0)) as plant:
        plant.reset(eq(0.3))
        plant.step(np.zeros(2), DT)
        assert not plant._client.getContactPoints(plant._body, plant._plane, linkIndexA=-1)
        assert plant.body_touches_ground()
    with build() as plant:
        plant.reset(eq(0.3))
        plant.step(np.zeros(2), DT)
        assert not plant.body_touches_ground()


def test_payload_option_errors():
    with pytest.raises(ValueError, match="payload_arm"):
        build(payload_mass=1.0, payload_swing=True)
    with pytest.raises(ValueError, match="payload_mass"):
        build(payload_mass=-1.0)


# ============================================================================================
# Actuation delay
# ============================================================================================
def test_actuation_delay_applies_the_previous_command_first():
    """delay 10 ms = 10 physics steps. From rest, a step to u = (2, 2) held 0.05 s on the delayed
    build equals, bit for bit, u = 0 for 10 ms and then u for 40 ms on the undelayed one; the
    undelayed build given u at once differs (measured |Δv| = 2.9e-3 m/s, |Δψ̇| = 7.8e-3 rad/s)."""
    u = np.array([2.0, 2.0])
    x0 = eq(PSI_EQ + 0.02)
    with build(actuation_delay=0.01) as d, build() as n:
        assert d.actuation_delay == pytest.approx(0.01)
        d.reset(x0)
        x_delayed_10 = d.step(u, 0.01)  # all of it before the command arrives
        n.reset(x0)
        x_zero_10 = n.step(np.zeros(2), 0.01)
        np.testing.assert_array_equal(x_delayed_10, x_zero_10)
        d.reset(x0)
        x_delayed = d.step(u, T)
        n.reset(x0)
        n.step(np.zeros(2), 0.01)
        x_shifted = n.step(u, 0.04)
        np.testing.assert_array_equal(x_delayed, x_shifted)
        n.reset(x0)
        x_now = n.step(u, T)
        assert abs(x_now[V] - x_delayed[V]) > 1e-3 and abs(x_now[PSID] - x_delayed[PSID]) > 3e-3
        # the command given last is still pending: reset() drops it (zero command first again)
        d.reset(x0)
        np.testing.assert_array_equal(d.step(u, T), x_delayed)


def test_actuation_delay_longer_than_the_period_is_a_pure_delay():
    """Holds of 5 ms with a 10 ms delay: the delayed build's states are the undelayed build's
    driven by the same inputs two periods late (zero before), bit for bit."""
    rng = np.random.default_rng(4)
    us = rng.uniform(-3, 3, (12, 2))
    late = np.vstack([np.zeros((2, 2)), us[:-2]])
    x0 = eq(PSI_EQ - 0.01, v=0.1)
    with build(actuation_delay=0.01) as d, build() as n:
        d.reset(x0)
        n.reset(x0)
        a = np.array([d.step(u, 0.005) for u in us])
        b = np.array([n.step(u, 0.005) for u in late])
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="actuation_delay"):
        build(actuation_delay=0.0105)


# ============================================================================================
# Pushes
# ============================================================================================
def _friction_impulse(plant) -> np.ndarray:
    """The ground's force on the multibody over the last physics step, times DT (3,) [N·s]."""
    total = np.zeros(3)
    for c in plant._client.getContactPoints(plant._body, plant._plane):
        # c[7]: normal on B (the plane) pointing at A (the segway); forces act on A
        total += c[9] * np.asarray(c[7]) + c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13])
    return total * DT


def _model_momentum_after_push(impulse: float, duration: float, dt: float = 1e-4) -> float:
    """Forward momentum after a push of ``impulse`` over ``duration`` from rest at ψ_eq, u = 0,
    in the reference model's pitch plane (θ̇ = 0), RK4 at ``dt``. A force F along f at the body
    COM, whose forward position is X + q(ψ), is the generalised force F·[1, p(ψ)] on (X, ψ); the
    momentum is P = (m_b + 2m_w)·v + m_b·p(ψ)·ψ̇."""
    m_b, m_w, J_w, a2, c2, B2, r, b, g = (P[k] for k in "m_b m_w J_w a2 c2 B2 r b gravity".split())
    force = impulse / duration

    def rate(s, pushing):
        v, psi, w = s
        c, sn = math.cos(psi), math.sin(psi)
        p, q = c2 * c - a2 * sn, a2 * c + c2 * sn
        tau = -2 * b * (v - r * w)
        F = force if pushing else 0.0
        M = np.array([[m_b + 2 * m_w + 2 * J_w / r**2, m_b * p], [m_b * p, B2 + m_b * (a2**2 + c2**2)]])
        v_dot, w_dot = np.linalg.solve(M, [tau / r + m_b * q * w**2 + F, -tau + m_b * g * q + F * p])
        return np.array([v_dot, w, w_dot])

    s = np.array([0.0, PSI_EQ, 0.0])
    for _ in range(round(duration / dt)):
        k1 = rate(s, True)
        k2 = rate(s + dt / 2 * k1, True)
        k3 = rate(s + dt / 2 * k2, True)
        k4 = rate(s + dt * k3, True)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (m_b + 2 * m_w) * s[0] + m_b * (c2 * math.cos(s[1]) - a2 * math.sin(s[1])) * s[2]


@pytest.mark.parametrize("impulse", [10.0, -10.0])
@pytest.mark.parametrize("theta", [0.0, 0.7])
def test_push_changes_forward_momentum_by_the_impulse(impulse, theta):
    """J = ±10 N·s over 0.1 s at the body COM of the balanced segway, u = 0; 0.2 s observed.

    Bookkeeping: forward momentum change = J + the ground's impulse (contact normal and friction
    forces summed over the physics steps), to 1e-6 N·s (measured 1e-8), at the push's end and
    0.1 s after it: the push delivered exactly J, along f, and then stopped.
    The ground takes some back: rolling without slip must spin the wheels up (2J_w/r² = 2.9 kg of
    apparent mass) and the push above the axle pitches the body. The reference model's pitch
    plane with the same push gives ΔP = ±9.3750 N·s (ΔP/J = 0.9375; 0.947 in the impulsive limit);
    measured |ΔP| 9.3725 to 9.3833 (the heading-dependent contact jitter of test_segway.py). Tolerance
    0.03 N·s; a push along x̂_body instead of f (cos ψ_eq = 0.990 of it horizontal) is 0.09 off.
    """
    f = np.array([math.cos(theta), math.sin(theta), 0.0])
    with build() as plant:
        plant.reset(eq(theta=theta))
        p0 = plant.linear_momentum()
        plant.push(impulse, 0.1)
        ground = np.zeros(3)
        for k in range(200):
            plant.step(np.zeros(2), DT)
            ground += _friction_impulse(plant)
            if k == 99:
                p_push = plant.linear_momentum()
                ground_push = ground.copy()
        p1 = plant.linear_momentum()
        x = plant.state()
    assert (p1 - p0) @ f == pytest.approx(impulse + ground @ f, abs=1e-6)
    assert (p_push - p0) @ f == pytest.approx(impulse + ground_push @ f, abs=1e-6)
    expected = _model_momentum_after_push(impulse, 0.1)
    assert expected == pytest.approx(0.9375 * impulse, abs=1e-3)
    assert (p_push - p0) @ f == pytest.approx(expected, abs=0.03)
    lateral = np.array([-f[1], f[0], 0.0])
    assert abs((p_push - p0) @ lateral) < 0.01 * abs(impulse)  # along f only
    assert np.sign(x[V]) == np.sign(impulse) and abs(x[V]) > 0.15


def test_push_spans_step_calls_and_independent_momentum_agrees():
    """A 0.1 s push stepped as 2 × 0.05 s equals it stepped as 100 × 1 ms, and the plant's
    momentum read-out equals Σ m·v recomputed from the link velocities here."""
    with build() as a, build() as b:
        for plant in (a, b):
            plant.reset(eq())
            plant.push(8.0, 0.1)
        xa = [a.step(np.zeros(2), T) for _ in range(2)][-1]
        xb = [b.step(np.zeros(2), DT) for _ in range(100)][-1]
        np.testing.assert_allclose(xa, xb, rtol=0, atol=1e-12)
        cl, body = a._client, a._body
        p = cl.getDynamicsInfo(body, -1)[0] * np.asarray(cl.getBaseVelocity(body)[0])
        for link in (0, 1):
            p += cl.getDynamicsInfo(body, link)[0] * np.asarray(cl.getLinkState(body, link, computeLinkVelocity=1)[6])
        np.testing.assert_allclose(a.linear_momentum(), p, rtol=1e-12)
        assert p[0] > 6.0
    with build() as c, pytest.raises(ValueError):
        c.push(1.0, 0.0)


# ============================================================================================
# Noisy sensor
# ============================================================================================
STD = np.array([0.01, 0.02, 0.005, 0.05, 0.0, 0.003, 0.04])


def test_noisy_sensor_statistics_and_true_state():
    """400 readings at one state: per-coordinate mean within 4σ/√n of 0 and std within
    4·σ/√(2n) (7 %) of σ; a σ = 0 coordinate is exact; true_state() is the plant's state."""
    plant = AnalyticPlant(segway(), 0.01)
    sensor = NoisySensor(plant, STD, np.random.default_rng(7))
    x0 = eq(PSI_EQ + 0.01, X=0.5, v=0.2)
    sensor.reset(x0)
    np.testing.assert_array_equal(sensor.true_state(), x0)
    reads = np.array([sensor.state() for _ in range(400)])
    err = reads - x0
    n = len(reads)
    on = STD > 0
    assert np.all(np.abs(err.mean(0)[on]) < 4 * STD[on] / math.sqrt(n))
    np.testing.assert_allclose(err.std(0, ddof=1)[on], STD[on], rtol=4 / math.sqrt(2 * n))
    np.testing.assert_array_equal(err[:, ~on], 0.0)
    np.testing.assert_array_equal(sensor.true_state(), x0)  # reading does not disturb the plant
    # step: the true state evolves as without the sensor; the returned reading is noisy
    twin = AnalyticPlant(segway(), 0.01)
    twin.reset(x0)
    noisy, truth = [], []
    for _ in range(30):
        noisy.append(sensor.step(np.array([0.5, 0.4]), T))
        truth.append(twin.step(np.array([0.5, 0.4]), T))
        np.testing.assert_array_equal(sensor.true_state(), truth[-1])
    d = np.array(noisy) - np.array(truth)
    assert np.all(np.abs(d[:, on]) < 5 * STD[on]) and np.all(np.abs(d[:, on]).max(0) > 0.5 * STD[on])


def test_noisy_sensor_deterministic_and_forwards_attributes():
    readings = []
    for seed in (11, 11, 12):
        with NoisySensor(build(), 0.01, np.random.default_rng(seed)) as sensor:
            sensor.reset(eq())
            sensor.push(5.0, 0.05)  # forwarded to the plant
            readings.append(np.array([sensor.step(np.zeros(2), T) for _ in range(4)]))
            assert sensor.physics_dt == DT and sensor.body_touches_ground() is False
            assert sensor.true_state()[V] > 0.05  # the push went through
            np.testing.assert_array_equal(sensor.noise_std, np.full(7, 0.01))
    np.testing.assert_array_equal(readings[0], readings[1])
    assert np.abs(readings[0] - readings[2]).max() > 1e-3
    with pytest.raises(AttributeError):
        NoisySensor(AnalyticPlant(segway(), 0.01), 0.1, np.random.default_rng(0)).push
    with pytest.raises(ValueError):
        NoisySensor(AnalyticPlant(segway(), 0.01), -0.1, np.random.default_rng(0))
