"""The controller's fast path against its references: the batched GP evaluator against the
direct closed form and GPyTorch+autograd; the condensed and sparse QPs against CVXPY."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.gp.fast import FastMeanJacobian
from pipeline.gp.gpytorch_reference import autograd_mean_and_jacobian, gpytorch_models
from pipeline.gp.kernel import KernelHypers
from pipeline.gp.posterior import GPPosterior
from pipeline.mpc.condensed import CondensedLTVQP
from pipeline.mpc.cvxpy_reference import solve_ltv_qp_cvxpy
from pipeline.mpc.qp import LTVQP, QPSettings


def _posterior(rng, n=60, d=4, n_out=3):
    """A moderate product-kernel posterior: angle in input 0, RBF on the rest."""
    s = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.normal(size=(n, d - 1))])
    y = np.column_stack([np.sin(s[:, 0]) * (1 + o) + s[:, 1:].sum(1) * 0.3 * o for o in range(n_out)])
    h = KernelHypers.from_dict({
        "periodic_dims": [0], "rbf_dims": list(range(1, d)),
        "outputscale": list(rng.uniform(0.5, 2.0, n_out)), "periodic_lengthscale": [[v] for v in rng.uniform(0.5, 2, n_out)],
        "period": [[2 * np.pi]] * n_out, "rbf_lengthscale": [list(rng.uniform(0.7, 3.0, d - 1)) for _ in range(n_out)],
        "noise": [1e-4] * n_out})
    return GPPosterior(s, y, h, y.mean(0), y.std(0)), s


def test_fast_mean_and_jacobian_match_closed_form_and_gpytorch():
    rng = np.random.default_rng(0)
    post, s = _posterior(rng)
    q = s[:20] + rng.normal(0, 0.1, (20, s.shape[1]))
    m_fast, j_fast = FastMeanJacobian(post)(q)
    m_ref, j_ref = post.mean_and_jacobian(q)
    np.testing.assert_allclose(m_fast, m_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(j_fast, j_ref, rtol=1e-9, atol=1e-11)
    m_gp, j_gp = autograd_mean_and_jacobian(gpytorch_models(post), post, torch.as_tensor(q))
    np.testing.assert_allclose(m_fast, m_gp.numpy(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(j_fast, j_gp.numpy(), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(FastMeanJacobian(post).mean(q), m_fast, rtol=0, atol=0)


def _instance(rng, nx, nu, N, state_bounds):
    A = np.eye(nx)[None] + 0.1 * rng.normal(size=(N, nx, nx))
    B = 0.2 * rng.normal(size=(N, nx, nu))
    C = 0.05 * rng.normal(size=(N, nx))
    x0 = rng.normal(size=nx)
    ref = rng.normal(size=nx)
    Q, Q_f, R = np.diag(rng.uniform(0.5, 2, nx)), np.diag(rng.uniform(5, 20, nx)), np.diag(rng.uniform(0.1, 1, nu))
    x_lo, x_hi = np.full((N + 1, nx), -np.inf), np.full((N + 1, nx), np.inf)
    if state_bounds:
        x_hi[1:, 0] = 0.3
    u_lo, u_hi = np.full((N, nu), -0.5), np.full((N, nu), 0.5)
    return dict(x0=x0, A=A, B=B, C=C, x_ref=ref, x_lo=x_lo, x_hi=x_hi, u_lo=u_lo, u_hi=u_hi), Q, R, Q_f


TIGHT = QPSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polish=True)


@pytest.mark.parametrize("seed,nx,nu,N,bounds", [(1, 7, 2, 20, False), (2, 4, 1, 10, True), (3, 7, 2, 12, True)])
@pytest.mark.parametrize("qp_class", [LTVQP, CondensedLTVQP])
def test_fast_qps_match_cvxpy(seed, nx, nu, N, bounds, qp_class):
    """Direct OSQP (sparse and condensed) and the CVXPY formulation agree to 1e-6."""
    rng = np.random.default_rng(seed)
    data, Q, R, Q_f = _instance(rng, nx, nu, N, bounds)
    sol = qp_class(nx, nu, N, Q, R, Q_f, TIGHT).solve(**data)
    assert sol.status == "solved"
    x_ref, u_ref, obj, status = solve_ltv_qp_cvxpy(data["x0"], data["A"], data["B"], data["C"], data["x_ref"], Q, R,
                                                   Q_f, data["x_lo"], data["x_hi"], data["u_lo"], data["u_hi"],
                                                   solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                                                   tol_feas=1e-12)
    assert status == "optimal"
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)
    np.testing.assert_allclose(sol.x, x_ref, atol=1e-6)
    assert sol.objective == pytest.approx(obj, rel=1e-6)


@pytest.mark.parametrize("qp_class", [LTVQP, CondensedLTVQP])
def test_fast_qps_match_cvxpy_on_a_segway_instance(qp_class):
    """A real instance: the segway model linearised along a perturbed equilibrium, the
    baseline MPC's weights (conf/mpc/segway_sim.yaml), N = 20, |u| ≤ 6, a goal 1 m ahead."""
    from conftest import segway

    from pipeline.dynamics import SystemDynamics

    model = segway()
    N, nx, nu = 20, 7, 2
    rng = np.random.default_rng(7)
    x_bar = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, model.psi_eq, 0.0], (N, 1)) + rng.normal(0, 0.02, (N, nx))
    A, B, C = SystemDynamics(model, 0.05, 5).affine(x_bar, np.zeros((N, nu)))
    Q, Q_f, R = np.diag([10, 10, 0, 0, 10, 1, 10.0]), np.diag([1000, 1000, 0, 1, 100, 100, 200.0]), np.diag([0.1, 0.1])
    ref = np.array([1.0, 0, 0, 0, 0, model.psi_eq, 0])
    data = dict(x0=x_bar[0], A=A, B=B, C=C, x_ref=ref, x_lo=np.full((N + 1, nx), -np.inf),
                x_hi=np.full((N + 1, nx), np.inf), u_lo=np.full((N, nu), -6.0), u_hi=np.full((N, nu), 6.0))
    # The sparse segway QP does not reach 1e-10 within 2e5 ADMM iterations (unstable over 20
    # steps: ill-conditioned); 1e-7 plus polishing onto the active set gives the optimum.
    settings = QPSettings(eps_abs=1e-7, eps_rel=1e-7, max_iter=200000, polish=True)
    sol = qp_class(nx, nu, N, Q, R, Q_f, settings).solve(**data)
    x_ref, u_ref, obj, status = solve_ltv_qp_cvxpy(data["x0"], A, B, C, ref, Q, R, Q_f, data["x_lo"], data["x_hi"],
                                                   data["u_lo"], data["u_hi"], solver="CLARABEL",
                                                   tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert sol.status == "solved" and status == "optimal"
    assert np.abs(u_ref).max() > 1.0  # a non-trivial instance
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)
    assert sol.objective == pytest.approx(obj, rel=1e-6)


@pytest.mark.parametrize("bounds", [False, True])
def test_condensed_answer_failing_its_kkt_check_falls_back_to_the_reference(monkeypatch, bounds):
    """DAQP's own answer passes the LDP's KKT check; a wrong one (here: perturbed by 1e-3) is
    caught, replaced by the Clarabel reference's solve and marked FALLBACK, a usable status."""
    from pipeline.mpc import condensed
    from pipeline.mpc.controller import SOLVED

    rng = np.random.default_rng(2)
    nx, nu, N = 4, 1, 10
    data, Q, R, Q_f = _instance(rng, nx, nu, N, bounds)
    qp = CondensedLTVQP(nx, nu, N, Q, R, Q_f)
    G, lo, hi, *_, finite = qp.condense(**data)
    w, lam, status, _ = qp._solve_ldp(G, lo, hi, finite)
    assert status == "solved" and np.any(lam != 0)  # some bound is active
    assert CondensedLTVQP.kkt_residual(G, lo, hi, w, lam) < 1e-12
    assert CondensedLTVQP.kkt_residual(G, lo, hi, w + 1e-3, lam) > condensed.KKT_TOL

    exact = qp.solve(**data)
    real = CondensedLTVQP._solve_ldp
    monkeypatch.setattr(CondensedLTVQP, "_solve_ldp",
                        lambda self, *a: (lambda w, lam, s, i: (w + 1e-3, lam, s, i))(*real(self, *a)))
    sol = qp.solve(**data)
    assert sol.status == condensed.FALLBACK and sol.status in SOLVED
    np.testing.assert_allclose(sol.u, exact.u, atol=1e-6)
    assert sol.objective == pytest.approx(exact.objective, rel=1e-8)


def test_a_horizon_that_overflows_is_refused_data_without_numpy_warnings():
    """Condensing multiplies the A_k over the horizon: along a plan far past anything physical the
    products overflow. The solve then says so (``data rejected``, a NaN plan, no input applied from
    it) and numpy warns of nothing; the next good data is solved as on a fresh object."""
    import warnings

    nx, nu, N = 2, 1, 40
    qp = CondensedLTVQP(nx, nu, N, np.eye(2), np.eye(1), np.eye(2))
    B, C, ref = np.ones((N, nx, nu)), np.zeros((N, nx)), np.zeros((N + 1, nx))
    inf = np.full((N + 1, nx), np.inf)
    bounds = (-inf, inf, -np.ones((N, 1)), np.ones((N, 1)))
    wild = np.tile(np.array([[1e9, 1.0], [0.0, 1e9]]), (N, 1, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = qp.solve(np.ones(2), wild, B, C, ref, *bounds)
    assert sol.status.startswith("data rejected: the states' responses over the horizon overflow")
    assert np.isnan(sol.u).all()
    calm = np.tile(np.array([[1.0, 0.05], [0.0, 1.0]]), (N, 1, 1))
    again = qp.solve(np.ones(2), calm, B, C, ref, *bounds)
    fresh = CondensedLTVQP(nx, nu, N, np.eye(2), np.eye(1), np.eye(2)).solve(np.ones(2), calm, B, C, ref, *bounds)
    assert again.status == fresh.status and np.array_equal(again.u, fresh.u)
