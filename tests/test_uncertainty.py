"""The GP's uncertainty along a plan (pipeline/uncertainty.py): the propagation against closed
forms of linear systems, the increment variance against the Python API's, and the band in the
rerun recording."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import fit_settings, rk4_transitions
from test_recording import SEGWAY, SEGWAY_INPUTS, read_rrd, rollout

from pipeline import api
from pipeline.recording import plan_ranges, record_closed_loops
from pipeline.systems import Coordinates
from pipeline.gp.training import fit_record
from pipeline.uncertainty import increment_variance, plan_std

T = 0.05


class _Linear:
    """x⁺ = A x (any u): affine() returns A at every point."""

    def __init__(self, A):
        self.A = np.asarray(A, dtype=float)

    def affine(self, x, u):
        n, nx = x.shape
        return np.broadcast_to(self.A, (n, nx, nx)).copy(), np.zeros((n, nx, u.shape[1])), np.zeros((n, nx))


def test_a_scalar_system_adds_up_its_geometric_series():
    """x⁺ = a x + w, Var w = q: Var x_k = q (1 + a² + … + a^{2(k−1)})."""
    a, q, N = 1.3, 0.04, 8
    std = plan_std(_Linear([[a]]), lambda x, u: np.full((len(x), 1), q), np.zeros((2, N + 1, 1)),
                   np.zeros((2, N, 1)))
    expected = np.sqrt([q * sum(a ** (2 * j) for j in range(k)) for k in range(N + 1)])
    np.testing.assert_allclose(std[0, :, 0], expected, rtol=1e-12)
    np.testing.assert_array_equal(std[0], std[1])


def test_a_double_integrator_carries_velocity_noise_into_position():
    """p⁺ = p + T v, v⁺ = v + w: Var v_k = k q, Var p_k = T² q (k − 1) k (2k − 1) / 6."""
    q, N = 0.01, 12
    std = plan_std(_Linear([[1.0, T], [0.0, 1.0]]), lambda x, u: np.column_stack([np.zeros(len(x)),
                                                                                  np.full(len(x), q)]),
                   np.zeros((1, N + 1, 2)), np.zeros((1, N, 1)))[0]
    k = np.arange(N + 1)
    np.testing.assert_allclose(std[:, 1] ** 2, k * q, rtol=1e-12)
    np.testing.assert_allclose(std[:, 0] ** 2, T**2 * q * (k - 1) * k * (2 * k - 1) / 6, rtol=1e-12, atol=1e-18)


def test_a_plan_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="N \\+ 1"):
        plan_std(_Linear([[1.0]]), lambda x, u: np.zeros((len(x), 1)), np.zeros((1, 5, 1)), np.zeros((1, 5, 1)))


def test_the_increment_variance_is_the_apis_posterior_variance():
    x, u, x_next = rk4_transitions(20, T, np.random.default_rng(0), [-np.pi, -5.0], [np.pi, 5.0], [-0.6], [0.6])
    coords = Coordinates(("theta", "theta_dot"), ("u",), ("theta",))
    record = fit_record(x, u, x_next, coords, ["theta", "theta_dot", "u"], None, T, fit_settings(), "unc")
    rng = np.random.default_rng(1)
    xq, uq = rng.uniform([-3, -4], [3, 4], (9, 2)), rng.uniform(-0.5, 0.5, (9, 1))
    np.testing.assert_allclose(increment_variance(record)(xq, uq), api.LearnedModel(record).variance(xq, uq),
                               rtol=1e-12, atol=1e-300)
    # Σ_1 is the one-step variance itself: A_0 Σ_0 A_0ᵀ = 0
    plan_x, plan_u = np.stack([xq[:4], xq[4:8]])[:, :, :], np.stack([uq[:3], uq[3:6]])
    std = plan_std(record.dynamics(), increment_variance(record), plan_x, plan_u)
    np.testing.assert_allclose(std[:, 1] ** 2, increment_variance(record)(plan_x[:, 0], plan_u[:, 0]), rtol=1e-10)
    assert np.all(std[:, 0] == 0.0) and np.all(np.diff(std[:, :, 1], axis=1) > -1e-12)


def test_the_recording_draws_the_plan_plus_and_minus_two_sigma(tmp_path):
    runs = {"gp": rollout(12, 7, 2, seed=1)}
    std = np.abs(np.random.default_rng(2).normal(0.0, 0.01, runs["gp"].plan_x.shape))
    path = record_closed_loops(tmp_path / "r.rrd", "diffgp_test", runs, SEGWAY, SEGWAY_INPUTS,
                               bands={"closed_loop": {"gp": std}})
    data, _ = read_rrd(path)
    lo, hi = plan_ranges(runs, 7)[5]
    strips = data[("/closed_loop/gp/plan/psi/band", False)]["LineStrips2D:strips"]
    assert len(strips) == 12 and all(len(s) == 2 for s in strips)
    upper, lower = (np.array(strips[4][j])[:, 1] for j in (0, 1))
    plan = runs["gp"].plan_x[4, :, 5]
    np.testing.assert_allclose(upper, (hi - (plan + 2 * std[4, :, 5])) / (hi - lo), atol=1e-5)
    np.testing.assert_allclose(lower, (hi - (plan - 2 * std[4, :, 5])) / (hi - lo), atol=1e-5)
