"""The PyBullet pendulum against the ODE θ̈ = (g/l) sin θ + u/(m l²)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import PARAMS, pendulum

from pipeline.plants.analytic import AnalyticPlant
from pipeline.plants.base import substeps_for
from pipeline.plants.pybullet_pendulum import PyBulletPendulum

HORIZON = 0.5  # s
# (x0, constant torque): near upright, hanging, fast, across the ±π seam, with and against gravity.
CASES = [
    ([0.3, 0.0], 0.0),
    ([0.3, 0.0], 0.5),
    ([-3.0, 1.0], -0.6),
    ([1.5, -2.0], 0.5),
    ([np.pi - 0.1, 3.0], 0.0),
    ([-0.2, 0.5], -0.6),
]
# Measured max |PyBullet − ODE| over these cases after 0.5 s at physics_dt = 1e-4: 5.8e-4
# (PyBullet's semi-implicit Euler is first order in physics_dt; see the convergence test).
# 2e-3 leaves a 3.5× margin and is still 100× smaller than the state change over 0.5 s
# (≥ 0.2 rad), so a sign, g/l or 1/(m l²) mistake is far outside it.
PLANT_TOL = 2e-3


def ode_reference(x0, u, period=HORIZON):
    """RK4 with 1 ms steps: converged to ~1e-12 (halving the step changes it by < 3e-12)."""
    return pendulum().step_numpy(np.asarray(x0, float), np.asarray([u], float), period, int(round(period / 1e-3)))


@pytest.fixture(scope="module")
def plant():
    with PyBulletPendulum(physics_dt=1e-4, **PARAMS) as p:
        yield p


@pytest.mark.parametrize(("x0", "u"), CASES)
def test_pybullet_matches_ode(plant, x0, u):
    plant.reset(np.array(x0))
    x_pb = plant.step(np.array([u]), HORIZON)
    x_ode = ode_reference(x0, u)
    assert np.abs(x_ode - np.asarray(x0)).max() > 0.1  # the test moves the pendulum
    np.testing.assert_allclose(x_pb, x_ode, rtol=0, atol=PLANT_TOL)


def test_pybullet_error_is_first_order_in_physics_dt():
    """Semi-implicit Euler: doubling physics_dt doubles the deviation from the ODE (measured 2.00)."""
    x0, u = [0.3, 0.0], 0.2
    errors = []
    for dt in (1e-4, 2e-4):
        with PyBulletPendulum(physics_dt=dt, **PARAMS) as p:
            p.reset(np.array(x0))
            errors.append(np.abs(p.step(np.array([u]), HORIZON) - ode_reference(x0, u)).max())
    assert 1.8 < errors[1] / errors[0] < 2.2


def _per_step_reference(x0, holds, physics_dt=1e-4):
    """The pendulum stepped as it was before the one-call holds: one stepSimulation of physics_dt
    (PyBullet's default variable step) per physics step, the torque re-sent at each."""
    from pipeline.plants.bullet import pybullet

    with PyBulletPendulum(physics_dt=physics_dt, **PARAMS) as p:
        p.reset(np.array(x0))
        out = []
        for u, period in holds:
            for _ in range(substeps_for(period, physics_dt)):
                p._client.setJointMotorControl2(p._body, 0, pybullet.TORQUE_CONTROL, force=float(u))
                p._client.stepSimulation()
            out.append(p.state())
    return np.array(out)


@pytest.mark.parametrize("one_call", [True, False])
def test_a_hold_in_one_call_is_the_per_step_loop_bit_for_bit(one_call, monkeypatch):
    """Holds of 0.05 s and 0.01 s, interleaved, through the real swing-up's range of states: the
    plant's trajectory (one stepSimulation of n substeps per hold, or one substep per call where
    :func:`one_call_holds` refuses) equals the per-physics-step loop's exactly, over 120 holds."""
    import pipeline.plants.pybullet_pendulum as module

    import platform

    x86 = platform.machine().lower() in ("x86_64", "amd64")
    assert module.one_call_holds(500, 1e-4) == x86 and module.one_call_holds(100, 1e-4) == x86
    if not one_call:
        monkeypatch.setattr(module, "one_call_holds", lambda n, dt: False)
    rng = np.random.default_rng(5)
    holds = [(float(rng.uniform(-0.6, 0.6)), 0.05 if k % 7 else 0.01) for k in range(120)]
    with PyBulletPendulum(physics_dt=1e-4, **PARAMS) as p:
        p.reset(np.array([-3.0, 0.0]))
        got = [p.step(np.array([u]), period) for u, period in holds[:60]]
        p.reset(got[-1])  # a reset between holds (the collect stage resets before every sample)
        got = np.array(got + [p.step(np.array([u]), period) for u, period in holds[60:]])
    expected = _per_step_reference([-3.0, 0.0], holds)
    assert np.ptp(expected[:, 0]) > 1.0  # the holds swing it
    np.testing.assert_array_equal(got, expected)


def test_pybullet_state_and_reset(plant):
    plant.reset(np.array([0.7, -1.3]))
    np.testing.assert_array_equal(plant.state(), [0.7, -1.3])
    # one 0.5 s hold equals two 0.25 s holds (the torque is re-sent every physics step)
    plant.reset(np.array([0.3, 0.0]))
    one = plant.step(np.array([0.2]), 0.5)
    plant.reset(np.array([0.3, 0.0]))
    plant.step(np.array([0.2]), 0.25)
    two = plant.step(np.array([0.2]), 0.25)
    np.testing.assert_array_equal(one, two)


def _direct_run():
    out = []
    with PyBulletPendulum(physics_dt=1e-4, **PARAMS) as p:
        for x0, u in CASES:
            p.reset(np.array(x0))
            for _ in range(5):
                out.append(p.step(np.array([u]), 0.05))
    return np.array(out)


def test_pybullet_direct_mode_is_deterministic():
    first, second = _direct_run(), _direct_run()
    assert first.tobytes() == second.tobytes()
    # and a reset really restarts: the same instance replays the same trajectory bit for bit
    with PyBulletPendulum(physics_dt=1e-4, **PARAMS) as p:
        runs = []
        for _ in range(2):
            p.reset(np.array([2.0, 1.0]))
            runs.append(np.array([p.step(np.array([-0.4]), 0.05) for _ in range(5)]))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_analytic_plant_is_rk4_at_physics_dt():
    system = pendulum()
    plant = AnalyticPlant(system, physics_dt=1e-3)
    plant.reset(np.array([0.3, 0.0]))
    got = plant.step(np.array([0.2]), 0.05)
    np.testing.assert_array_equal(got, system.step_numpy(np.array([0.3, 0.0]), np.array([0.2]), 0.05, 50))
    np.testing.assert_array_equal(plant.state(), got)
    np.testing.assert_allclose(got, ode_reference([0.3, 0.0], 0.2, 0.05), rtol=0, atol=1e-12)


def test_substeps_for():
    assert substeps_for(0.05, 1e-4) == 500
    assert substeps_for(0.01, 1e-4) == 100
    assert substeps_for(1e-4, 1e-4) == 1
    for bad in (0.00015, 0.05 + 3e-5, 1e-5):  # not a multiple; less than one physics step
        with pytest.raises(ValueError, match="not a multiple"):
            substeps_for(bad, 1e-4)


def test_plant_step_rejects_non_multiple_period(plant):
    plant.reset(np.array([0.0, 0.0]))
    with pytest.raises(ValueError, match="not a multiple"):
        plant.step(np.array([0.0]), 0.01005)
    with pytest.raises(ValueError, match="not a multiple"):
        AnalyticPlant(pendulum(), 1e-3).step(np.array([0.0]), 0.0105)


def test_a_plant_prints_nothing_of_pybullet_s_own():
    """PyBullet's build banner (on import, to stderr) and its ``argv[0]=`` (on connect, to stdout)
    are silenced: a fresh interpreter that builds and closes a plant prints only its own line."""
    code = ("from pipeline.plants.pybullet_pendulum import PyBulletPendulum\n"
            "p = PyBulletPendulum(0.25, 0.5, 9.81, 1e-3)\np.close()\nprint('own line')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "own line\n" and proc.stderr == "", (proc.stdout, proc.stderr)


def test_a_disconnected_client_keeps_no_bound_function():
    """The client binds each PyBullet function to its id once; after disconnect none is kept, so
    a stale call is refused as not connected instead of reaching whichever client got the id next."""
    from pipeline.plants.bullet import direct_client, pybullet

    client = direct_client()
    assert client.getNumBodies() == 0 and "getNumBodies" in client.__dict__
    other_before = direct_client()
    client.disconnect()
    assert "getNumBodies" not in client.__dict__
    reuser = direct_client()  # may get the freed id
    with pytest.raises(pybullet.error):
        client.getNumBodies()
    reuser.disconnect()
    other_before.disconnect()
