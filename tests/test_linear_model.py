"""The affine least-squares baseline: the ridge fit against numpy's least squares and the closed-form
normal equations, and AffineDynamics' (A, B, C) against its own predict()."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import central_jacobian

from pipeline.dynamics import AffineDynamics
from pipeline.linear_model import AffineFit, fit_affine

# the segway layout of stages/fit.py: states X, Y, θ, v, θ̇, ψ, ψ̇; inputs u_left, u_right;
# s = [x; u][2:], learned outputs θ..ψ̇, X and Y by midpoint kinematics from θ and v
NX, NU, T = 7, 2, 0.05
IN_IDX, OUT_IDX, KIN = [2, 3, 4, 5, 6, 7, 8], [2, 3, 4, 5, 6], (0, 1, 2, 3)


def _data(rng, n=50, d=4, n_out=3, noise=0.1):
    """Inputs of very different scales and offsets, targets affine in them plus noise."""
    scale, offset = np.array([1e-3, 1.0, 30.0, 5.0])[:d], np.array([0.0, -2.0, 100.0, 1.0])[:d]
    s = offset + scale * rng.normal(size=(n, d))
    W, b = rng.normal(size=(n_out, d)) / scale, rng.normal(size=n_out)
    return s, s @ W.T + b + noise * rng.normal(size=(n, n_out)), W, b


def _augmented(s):
    return np.hstack([s, np.ones((len(s), 1))])


def _split(theta):
    """[W | b] from the stacked solution θ ((d + 1), n_out)."""
    return theta[:-1].T, theta[-1]


def test_ridge_zero_is_plain_least_squares():
    s, y, _, _ = _data(np.random.default_rng(0))
    fit = fit_affine(s, y, 0.0)
    W, b = _split(np.linalg.lstsq(_augmented(s), y, rcond=None)[0])
    np.testing.assert_allclose(fit.W, W, rtol=1e-9, atol=0)
    np.testing.assert_allclose(fit.b, b, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("ridge", [1e-3, 0.5])
def test_ridge_matches_normal_equations_and_augmented_lstsq(ridge):
    """min (1/n) ‖y − W s − b‖² + λ Σ σ_j² W_oj²: (XᵀX/n + λ diag(σ², 0)) θ = Xᵀy/n, X = [s, 1].

    Measured agreement 4e-13 relative (W), 1e-13 (b); the ridge moves W by 1e-3 (λ = 1e-3) and
    0.3 (λ = 0.5) relative."""
    s, y, _, _ = _data(np.random.default_rng(1))
    n, d = s.shape
    fit = fit_affine(s, y, ridge)
    X, P = _augmented(s), np.diag(np.append(s.std(0) ** 2, 0.0))
    W, b = _split(np.linalg.solve(X.T @ X / n + ridge * P, X.T @ y / n))
    np.testing.assert_allclose(fit.W, W, rtol=1e-8, atol=0)
    np.testing.assert_allclose(fit.b, b, rtol=1e-8, atol=1e-8)
    stacked = np.vstack([X, np.sqrt(n * ridge) * np.sqrt(P)])
    W2, b2 = _split(np.linalg.lstsq(stacked, np.vstack([y, np.zeros((d + 1, y.shape[1]))]), rcond=None)[0])
    np.testing.assert_allclose(fit.W, W2, rtol=1e-8, atol=0)
    np.testing.assert_allclose(fit.b, b2, rtol=1e-8, atol=1e-8)
    assert np.abs(fit.W - fit_affine(s, y, 0.0).W).max() > 0  # the ridge does act


def test_ridge_means_the_same_across_units_and_dataset_sizes():
    """Rescaling or shifting inputs, or repeating every point, leaves the fitted map unchanged."""
    s, y, _, _ = _data(np.random.default_rng(2))
    fit = fit_affine(s, y, 0.3)
    scale, shift = np.array([1e3, 0.1, 7.0, 1.0]), np.array([5.0, 0.0, -40.0, 2.0])
    moved = fit_affine(s * scale + shift, y, 0.3)
    np.testing.assert_allclose(moved.mean(s * scale + shift), fit.mean(s), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fit_affine(np.tile(s, (3, 1)), np.tile(y, (3, 1)), 0.3).mean(s), fit.mean(s),
                               rtol=1e-10, atol=1e-10)


def test_noiseless_affine_map_recovered_exactly():
    s, y, W, b = _data(np.random.default_rng(3), noise=0.0)
    fit = fit_affine(s, y, 0.0)
    np.testing.assert_allclose(fit.W, W, rtol=1e-9, atol=0)
    np.testing.assert_allclose(fit.b, b, rtol=0, atol=1e-9)


def test_constant_input_gets_zero_weight():
    rng = np.random.default_rng(4)
    s, y, _, _ = _data(rng, d=3)
    s[:, 1] = 0.1  # e.g. an input never excited in the data
    for ridge in (0.0, 1e-4):
        fit = fit_affine(s, y, ridge)
        assert np.isfinite(fit.W).all() and np.isfinite(fit.b).all()
        np.testing.assert_array_equal(fit.W[:, 1], 0.0)


def test_fit_rejects_bad_arguments():
    s, y = np.zeros((5, 2)), np.zeros((5, 1))
    with pytest.raises(ValueError, match="ridge"):
        fit_affine(s, y, -1.0)
    with pytest.raises(ValueError, match=r"\(n, d\)"):
        fit_affine(s, y[:4], 0.0)
    with pytest.raises(ValueError, match="finite"):
        fit_affine(np.full((5, 2), np.nan), y, 0.0)


def test_affine_fit_dict_round_trip():
    fit = AffineFit(np.random.default_rng(5).normal(size=(5, 7)), np.arange(5.0))
    d = json.loads(json.dumps(fit.to_dict()))  # plain lists, as in an artifact's meta
    back = AffineFit.from_dict(d)
    np.testing.assert_array_equal(back.W, fit.W)
    np.testing.assert_array_equal(back.b, fit.b)
    with pytest.raises(ValueError, match="n_out"):
        AffineFit(np.zeros((3, 2)), np.zeros(2))


# --- AffineDynamics ------------------------------------------------------------------------------
def _segway_model(rng, kinematics=KIN):
    fit = AffineFit(0.05 * rng.normal(size=(len(OUT_IDX), len(IN_IDX))), 0.01 * rng.normal(size=len(OUT_IDX)))
    return AffineDynamics(fit, IN_IDX, NX, NU, T, output_index=OUT_IDX, kinematics=kinematics)


def _points(rng, n=6):
    return rng.uniform(-1, 1, (n, NX)) * [1, 1, np.pi, 1, 1, 0.2, 1], rng.uniform(-3, 3, (n, NU))


def test_affine_dynamics_jacobian_matches_finite_differences():
    """Learned rows linear, X/Y rows smooth: central differences at eps 1e-5 differ by 2e-11
    (measured); the X/Y entries are up to 5e-2 (A) and 2e-3 (B), so a wrong midpoint factor would
    be off by ~1e-3, far outside the 1e-8 tolerance."""
    rng = np.random.default_rng(6)
    dyn = _segway_model(rng)
    x, u = _points(rng)
    A, B, C = dyn.affine(x, u)
    np.testing.assert_allclose(A, central_jacobian(lambda xx: dyn.predict(xx, u), x, 1e-5), rtol=0, atol=1e-8)
    np.testing.assert_allclose(B, central_jacobian(lambda uu: dyn.predict(x, uu), u, 1e-5), rtol=0, atol=1e-8)
    assert np.abs(A[:, :2][:, :, [2, 3]]).max() > 1e-2 and np.abs(B[:, :2]).max() > 1e-4  # X, Y rows non-trivial
    # predict is the affine model at its linearisation point
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C,
                               dyn.predict(x, u), rtol=0, atol=1e-13)


def test_affine_dynamics_learned_rows_are_the_fit_itself():
    """The affine model of an affine model is itself: A, B rows = I + W scattered, C = b."""
    rng = np.random.default_rng(7)
    dyn = _segway_model(rng)
    x, u = _points(rng)
    A, B, C = dyn.affine(x, u)
    J = np.concatenate([A, B], axis=2)[:, OUT_IDX]  # ∂x⁺/∂[x; u] of the learned rows
    expected = np.eye(NX, NX + NU)[OUT_IDX]
    expected[:, IN_IDX] += dyn.fit.W
    np.testing.assert_array_equal(J, np.broadcast_to(expected, J.shape))
    np.testing.assert_allclose(C[:, OUT_IDX], np.broadcast_to(dyn.fit.b, (len(x), len(OUT_IDX))), rtol=0, atol=1e-14)
    m = dyn.fit.mean(np.hstack([x, u])[:, IN_IDX])
    np.testing.assert_allclose(dyn.predict(x, u)[:, OUT_IDX], x[:, OUT_IDX] + m, rtol=0, atol=1e-15)
    # X, Y: midpoint kinematics from the model's own θ⁺, v⁺
    x_next = dyn.predict(x, u)
    th_m, v_m = (x[:, 2] + x_next[:, 2]) / 2, (x[:, 3] + x_next[:, 3]) / 2
    np.testing.assert_allclose(x_next[:, 0], x[:, 0] + T * v_m * np.cos(th_m), rtol=0, atol=1e-14)
    np.testing.assert_allclose(x_next[:, 1], x[:, 1] + T * v_m * np.sin(th_m), rtol=0, atol=1e-14)


def test_affine_dynamics_from_a_fit_on_the_stage_layout():
    """fit_affine on (s, y) formed as stages/fit.py forms them recovers a noiseless linear model."""
    rng = np.random.default_rng(8)
    truth = _segway_model(rng)
    x, u = _points(rng, 40)
    s, y = np.hstack([x, u])[:, IN_IDX], (truth.predict(x, u) - x)[:, OUT_IDX]
    dyn = AffineDynamics(fit_affine(s, y, 0.0), IN_IDX, NX, NU, T, OUT_IDX, KIN)
    xq, uq = _points(rng)
    np.testing.assert_allclose(dyn.predict(xq, uq), truth.predict(xq, uq), rtol=0, atol=1e-12)


def test_affine_dynamics_checks_layout():
    fit = AffineFit(np.zeros((5, 7)), np.zeros(5))
    with pytest.raises(ValueError, match="inputs"):
        AffineDynamics(fit, IN_IDX[:-1], NX, NU, T, OUT_IDX, KIN)
    with pytest.raises(ValueError, match="outputs"):
        AffineDynamics(fit, IN_IDX, NX, NU, T, OUT_IDX[:-1], KIN)
    with pytest.raises(ValueError, match="neither learned nor planar"):
        AffineDynamics(fit, IN_IDX, NX, NU, T, OUT_IDX)
