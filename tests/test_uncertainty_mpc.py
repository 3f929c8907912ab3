"""The uncertainty-aware GP-MPC: soft state bounds (condensed LDP and the Clarabel reference
against an independent CVXPY slack formulation), the propagated σ_k against its closed form, the
tightened bounds, and a reused controller instance whose every QP is checked."""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import pytest

from conftest import random_ltv_instance

from pipeline.mpc.clarabel_reference import SOLVED as REFERENCE_SOLVED, solve_ltv_qp_clarabel
from pipeline.mpc.condensed import CondensedLTVQP
from pipeline.mpc.controller import LTVMPC, MPCSettings
from pipeline.mpc.qp import LTVQP
from pipeline.mpc.reference_check import ReferenceCheckedQP
from pipeline.uncertainty import lqr_gains, propagated_std, tightened_bounds


def cvxpy_soft(p, weight):
    """The soft-bounded QP written out with explicit slacks: lo ≤ x − e ≤ hi, cost + ρ Σ e²."""
    x, u = cp.Variable((p.N + 1, p.nx)), cp.Variable((p.N, p.nu))
    e = cp.Variable((p.N + 1, p.nx))
    cost = sum(cp.quad_form(x[k] - p.x_ref, p.Q) + cp.quad_form(u[k], p.R) for k in range(p.N))
    cost += cp.quad_form(x[p.N] - p.x_ref, p.Q_f) + weight * cp.sum_squares(e)
    cons = [x[0] == p.x0, e[0] == 0]
    for k in range(p.N):
        cons += [x[k + 1] == p.A[k] @ x[k] + p.B[k] @ u[k] + p.C[k], u[k] >= p.u_lo[k], u[k] <= p.u_hi[k]]
    for k in range(1, p.N + 1):
        for i in range(p.nx):
            if np.isfinite(p.x_lo[k, i]):
                cons.append(x[k, i] - e[k, i] >= p.x_lo[k, i])
            if np.isfinite(p.x_hi[k, i]):
                cons.append(x[k, i] - e[k, i] <= p.x_hi[k, i])
            if not (np.isfinite(p.x_lo[k, i]) or np.isfinite(p.x_hi[k, i])):
                cons.append(e[k, i] == 0)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == cp.OPTIMAL, prob.status
    return x.value, u.value, prob.value


def _squeezed(p):
    """The instance with its state bounds moved 0.5 inward: hard, it is often infeasible."""
    lo, hi = p.x_lo + 0.5, p.x_hi - 0.5
    cross = lo > hi  # (both sides finite there) a 0.1-wide box at the old one's centre
    mid = np.where(cross, 0.5 * (np.where(cross, p.x_lo, 0.0) + np.where(cross, p.x_hi, 0.0)), 0.0)
    lo[cross], hi[cross] = mid[cross] - 0.05, mid[cross] + 0.05
    return dataclasses.replace(p, x_lo=lo, x_hi=hi)


def _solve(qp, p):
    return qp.solve(p.x0, p.A, p.B, p.C, p.x_ref, p.x_lo, p.x_hi, p.u_lo, p.u_hi)


@pytest.mark.parametrize("nx,nu,N,seed", [(2, 1, 8, 0), (3, 2, 10, 1), (4, 1, 12, 2), (4, 2, 15, 3)])
@pytest.mark.parametrize("weight", [10.0, 1e4])
def test_soft_bounds_match_an_explicit_slack_formulation(nx, nu, N, seed, weight):
    """Condensed (DAQP on the augmented LDP) and the Clarabel reference both equal CVXPY's slack
    QP on squeezed instances (the same bounds as hard constraints are infeasible on some)."""
    p = _squeezed(random_ltv_instance(np.random.default_rng(seed), nx, nu, N))
    x_ref, u_ref, obj = cvxpy_soft(p, weight)
    sol = _solve(CondensedLTVQP(nx, nu, N, p.Q, p.R, p.Q_f, soft_weight=weight), p)
    assert sol.status == "solved"
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)
    np.testing.assert_allclose(sol.x, x_ref, atol=1e-6)
    assert sol.objective == pytest.approx(obj, rel=1e-7, abs=1e-9)
    x_c, u_c, obj_c, status = solve_ltv_qp_clarabel(p.x0, p.A, p.B, p.C, p.x_ref, p.Q, p.R, p.Q_f, p.x_lo, p.x_hi,
                                                    p.u_lo, p.u_hi, soft_weight=weight)
    assert status in REFERENCE_SOLVED  # (a weight of 1e4 can leave the polish's KKT residual above its 1e-9)
    np.testing.assert_allclose(u_c, u_ref, atol=1e-6)
    assert obj_c == pytest.approx(obj, rel=1e-7, abs=1e-9)


def test_soft_bounds_keep_an_infeasible_qp_solvable_and_tend_to_the_hard_optimum():
    """Where the hard QP is infeasible the soft one is solved, its violation falling as the weight
    grows; on a feasible instance a large weight gives the hard optimum."""
    rng = np.random.default_rng(4)
    found = False
    for _ in range(20):
        p = _squeezed(random_ltv_instance(rng, 3, 1, 10))
        if _solve(CondensedLTVQP(3, 1, 10, p.Q, p.R, p.Q_f), p).status == "primal infeasible":
            found = True
            break
    assert found, "no infeasible squeezed instance"
    violation = []
    for weight in (1.0, 1e2, 1e4):
        sol = _solve(CondensedLTVQP(3, 1, 10, p.Q, p.R, p.Q_f, soft_weight=weight), p)
        assert sol.status == "solved"
        violation.append(float(np.nanmax(np.maximum(p.x_lo - sol.x, sol.x - p.x_hi)[1:])))
    assert violation[0] > violation[1] > violation[2] > 0
    feasible = random_ltv_instance(np.random.default_rng(5), 3, 1, 10)
    hard = _solve(CondensedLTVQP(3, 1, 10, feasible.Q, feasible.R, feasible.Q_f), feasible)
    soft = _solve(CondensedLTVQP(3, 1, 10, feasible.Q, feasible.R, feasible.Q_f, soft_weight=1e9), feasible)
    assert hard.status == soft.status == "solved"
    np.testing.assert_allclose(soft.u, hard.u, atol=1e-5)


def test_the_sparse_osqp_form_refuses_soft_bounds():
    with pytest.raises(ValueError, match="condensed"):
        LTVQP(2, 1, 5, np.eye(2), np.eye(1), np.eye(2), soft_weight=10.0)
    with pytest.raises(ValueError, match="positive"):
        CondensedLTVQP(2, 1, 5, np.eye(2), np.eye(1), np.eye(2), soft_weight=0.0)


def test_propagated_std_matches_the_closed_form_of_a_scalar_chain():
    """x⁺ = a x + w, w ~ N(0, σ²): Var x_k = σ² Σ_{j<k} a^{2j}; and a 2-state chain against
    the covariance recursion written out with its off-diagonal terms."""
    a, var, N = 1.3, 0.04, 6
    std = propagated_std(np.full((1, N, 1, 1), a), np.full((1, N, 1), var))[0, :, 0]
    expected = [np.sqrt(var * sum(a ** (2 * j) for j in range(k))) for k in range(N + 1)]
    np.testing.assert_allclose(std, expected, rtol=1e-12)
    rng = np.random.default_rng(0)
    A, v = rng.normal(size=(N, 2, 2)), rng.uniform(0.1, 1.0, (N, 2))
    cov = np.zeros((2, 2))
    for k in range(N):
        cov = A[k] @ cov @ A[k].T + np.diag(v[k])
    np.testing.assert_allclose(propagated_std(A[None], v[None])[0, -1], np.sqrt(np.diag(cov)), rtol=1e-12)


def test_lqr_gains_reach_the_infinite_horizon_gain_and_stabilise():
    """Over a long horizon the first time-varying gain is the DARE's; A + BK is then stable
    where A is not."""
    from scipy.linalg import solve_discrete_are

    A, B = np.array([[1.0, 0.1], [0.4, 1.0]]), np.array([[0.0], [0.1]])
    Q, R = np.diag([3.0, 0.2]), np.diag([0.05])
    K = lqr_gains(np.tile(A, (200, 1, 1)), np.tile(B, (200, 1, 1)), Q, R, Q)
    P = solve_discrete_are(A, B, Q, R)
    K_inf = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-9)
    assert np.abs(np.linalg.eigvals(A)).max() > 1 > np.abs(np.linalg.eigvals(A + B @ K[0])).max()
    # the last gain is the one-step problem's, from P_N = Q_f
    np.testing.assert_allclose(K[-1], -np.linalg.solve(R + B.T @ Q @ B, B.T @ Q @ A), rtol=1e-12)


def test_tightened_bounds_shrink_finite_sides_and_meet_at_the_centre_when_they_cross():
    lo = np.array([-1.0, -np.inf, 0.0, -np.inf])
    hi = np.array([1.0, 2.0, 0.2, np.inf])
    m = np.array([0.3, 0.5, 0.5, 1.0])
    t_lo, t_hi = tightened_bounds(lo, hi, m)
    np.testing.assert_array_equal(t_lo, [-0.7, -np.inf, 0.1, -np.inf])
    np.testing.assert_array_equal(t_hi, [0.7, 1.5, 0.1, np.inf])


class _BoundsSeen:
    """A QP form that records the state bounds the controller hands it (then solves them)."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []
        self.nx, self.nu, self.N = inner.nx, inner.nu, inner.N

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None):
        self.seen.append((np.array(x_lo), np.array(x_hi)))
        return self.inner.solve(x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=warm)


class _LinearGP:
    """x⁺ = A x + B u with a state-dependent increment variance σ²(x, u) = s (1 + 10 x₀²): the
    uncertainty grows away from the data (x₀ = 0), so the tightening changes along the plan."""

    nx, nu = 2, 1
    A = np.array([[1.0, 0.1], [0.2, 1.0]])
    B = np.array([[0.0], [0.2]])

    def predict(self, x, u):
        return np.atleast_2d(np.atleast_2d(x) @ self.A.T + np.atleast_2d(u) @ self.B.T)

    def affine(self, x, u):
        n = np.atleast_2d(x).shape[0]
        return np.tile(self.A, (n, 1, 1)), np.tile(self.B, (n, 1, 1)), np.zeros((n, 2))

    @staticmethod
    def variance(x, u):
        x = np.atleast_2d(x)
        return 1e-4 * (1.0 + 10.0 * x[:, :1] ** 2) * np.ones((1, 2))


def _controller(sigmas, weight=1e3, x_ref=(0.0, 0.0), feedback=True):
    settings = MPCSettings(horizon=15, Q=[5.0, 0.1], R=[0.01], Q_f=[50.0, 1.0], x_ref=list(x_ref), u_lo=[-2.0],
                           u_hi=[2.0], x_lo=[-0.4, -1.0], x_hi=[0.4, 1.0], candidate="shifted",
                           state_bound_weight=weight, tighten_sigmas=sigmas, tighten_feedback=feedback)
    seen = {}

    def form(*args, **kwargs):
        seen["qp"] = _BoundsSeen(ReferenceCheckedQP(CondensedLTVQP(*args, **kwargs)))
        return seen["qp"]

    model = _LinearGP()
    return LTVMPC(model, settings, qp_class=form, variance=model.variance), seen


@pytest.mark.parametrize("feedback", [True, False])
def test_a_reused_controller_tightens_by_the_propagated_std_on_every_step(feedback):
    """One controller instance over 40 steps of its own model: every QP it hands over has the
    bounds x_lo + c σ_k, x_hi − c σ_k with σ_k recomputed independently along that step's
    candidate (through A + B K_k with feedback, A open loop), every solve equals the Clarabel
    reference's, and the σ_k it reports are those."""
    model = _LinearGP()
    mpc, seen = _controller(sigmas=2.0, feedback=feedback)
    x = np.array([0.35, 0.5])
    for _ in range(40):
        prev = None if mpc._plan is None else (mpc._plan[0].copy(), mpc._plan[1].copy())
        result = mpc.step(x)
        x_bar = np.tile(x, (16, 1)) if prev is None else np.vstack([x, prev[0][2:], prev[0][-1:]])
        u_bar = np.zeros((15, 1)) if prev is None else np.vstack([prev[1][1:], prev[1][-1:]])
        if prev is not None:  # one iteration after the first step: the bounds of this candidate
            A, B = np.tile(model.A, (15, 1, 1)), np.tile(model.B, (15, 1, 1))
            if feedback:
                A = A + B @ lqr_gains(A, B, np.diag([5.0, 0.1]), np.diag([0.01]), np.diag([50.0, 1.0]))
            std = propagated_std(A[None], model.variance(x_bar[:-1], u_bar)[None])[0]
            lo, hi = seen["qp"].seen[-1]
            box = np.array([0.4, 1.0])
            crossed = 2.0 * std[1:] > box  # the symmetric box's margins meet at its centre, 0
            np.testing.assert_allclose(lo[1:], np.where(crossed, 0.0, -box + 2.0 * std[1:]), rtol=1e-12)
            np.testing.assert_allclose(hi[1:], np.where(crossed, 0.0, box - 2.0 * std[1:]), rtol=1e-12)
            np.testing.assert_allclose(result.tightening_std, std, rtol=1e-12)
            assert (std[1:] > 0).all()
            if not feedback:  # open loop, the unstable chain's σ grows along the plan
                assert std[-1, 0] > 2 * std[1, 0]
        x = model.predict(x, result.u)[0]
    checked = seen["qp"].inner
    assert len(checked.first_input_diff) == 40
    assert checked.max_first_input_diff() < 1e-6
    assert abs(x[0]) < 0.05  # it regulates


def test_tightening_keeps_a_margin_from_the_bound_where_the_model_is_uncertain():
    """Tracking x₀ = 0.38 just inside the bound x₀ ≤ 0.4: untightened, the loop settles at the
    reference; tightened by c = 3, at least 3 σ_1 (the one-step std there) below the bound."""
    settled = {}
    for sigmas in (0.0, 3.0):
        mpc, _ = _controller(sigmas=sigmas, x_ref=[0.38, 0.0])
        x = np.array([0.0, 0.0])
        for _ in range(60):
            result = mpc.step(x)
            x = _LinearGP().predict(x, result.u)[0]
        settled[sigmas] = (x[0], result.tightening_std)
    assert settled[0.0][1] is None and abs(settled[0.0][0] - 0.38) < 1e-3
    x_tight, std = settled[3.0]
    assert x_tight < 0.4 - 3.0 * std[1, 0] + 1e-3
    assert 3.0 * std[1, 0] > 0.03  # a margin that matters


def test_tightening_needs_a_variance():
    settings = MPCSettings(horizon=5, Q=[1.0, 1.0], R=[1.0], Q_f=[1.0, 1.0], x_ref=[0.0, 0.0], u_lo=[-1.0],
                           u_hi=[1.0], tighten_sigmas=2.0)
    with pytest.raises(ValueError, match="variance"):
        LTVMPC(_LinearGP(), settings)


@pytest.mark.parametrize(("overrides", "message"), [
    (["mpc.tightened.x_lo=null", "mpc.tightened.x_hi=null"], r"\['gp_tight'\] need mpc.tightened.x_lo or x_hi"),
    (["mpc.qp_form=sparse"], "soft bounds .* need mpc.qp_form: condensed"),
    (["mpc.tightened.sigmas=-1"], "mpc.tightened.sigmas"),
    (["mpc.tightened.bound_weight=0"], "mpc.tightened.bound_weight"),
    (["stage=bench", "mpc.state_bound_weight=5", "system.closed_loop.models=[gp]"],
     "mpc.state_bound_weight: stage=bench times every QP form"),
    (["mpc.state_bound_weight=5", "mpc.qp_form=sparse", "system.closed_loop.models=[gp]"],
     "mpc.state_bound_weight: soft state bounds need mpc.qp_form: condensed"),
    (["system.closed_loop.models=[affine_tight]"], r"\['affine_tight'\] not among"),
    (["system.closed_loop.models=[gp_affine_tight]", "model.affine_mean_gp=false"],
     "gp_affine needs model.affine_mean_gp=true"),
    (["mpc.trust_x=[1,1,1,1,1,1,1]"], "would soften the state trust region too"),
    (["mpc.state_bound_weight=5", "mpc.trust_x=[1,1,1,1,1,1,1]", "system.closed_loop.models=[gp]"],
     "mpc.state_bound_weight: would soften the state trust region too"),
])
def test_config_errors_name_the_key(overrides, message):
    from conftest import compose_config

    from pipeline import config as schema
    from pipeline.errors import ConfigError

    stage = [] if any(o.startswith("stage=") for o in overrides) else ["stage=evaluate"]
    with compose_config([*stage, "system=segway_sim", *overrides]) as cfg:
        with pytest.raises(ConfigError, match=message):
            schema.check(cfg)


def test_the_stages_build_the_tightened_controller_from_the_gps_record(tmp_path):
    """controller_for('gp_tight') is the gp record's dynamics with mpc.tightened's soft bounds,
    its σ multiple and that record's variance; controller_for('gp') is untouched by them."""
    from conftest import compose_config

    from pipeline import api
    from stages import factories

    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (30, 2))
    u = rng.uniform(-1, 1, (30, 1))
    model = api.fit(x, u, x + 0.05 * np.c_[x[:, 1], u[:, 0]], period=0.05, state_names=["theta", "theta_dot"],
                    input_names=["u"], angle_states=["theta"], restarts=1, max_iter=20)
    with compose_config(["system=pendulum", f"paths.data={tmp_path}", "mpc.tightened.x_lo=[-inf,-2.0]",
                         "mpc.tightened.x_hi=[inf,2.0]", "mpc.tightened.sigmas=1.5"]) as cfg:
        path = factories.catalog(cfg).gp_model(cfg.system.closed_loop.dataset)
        path.parent.mkdir(parents=True)
        model.save(path)
        plain = factories.controller_for(cfg, "gp", cfg.system.closed_loop.dataset, 0.05, "test")
        tight = factories.controller_for(cfg, "gp_tight", cfg.system.closed_loop.dataset, 0.05, "test")
    assert plain.s.tighten_sigmas == 0 and plain.s.x_lo is None and plain.variance is None
    assert tight.s.tighten_sigmas == 1.5 and tight.s.x_hi == [np.inf, 2.0] and tight.s.state_bound_weight == 1000.0
    s = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(tight.variance(s[:, :2], s[:, 2:])[0], model.record.posterior().variance(s)[0])
    result = tight.step(np.array([3.0, 0.0]))
    assert result.status == "solved" and result.tightening_std.shape == (tight.N + 1, 2)


def test_a_closed_loop_records_the_sigma_it_tightened_by_and_reads_it_back(tmp_path):
    """run_closed_loop keeps each step's σ_k (n, N+1, nx) in the rollout, the record round-trips
    it; an untightened loop has none."""
    from pipeline.closed_loop import run_closed_loop
    from pipeline.records import Rollout

    class _Plant:
        def __init__(self):
            self.x = None

        def reset(self, x0):
            self.x = np.array(x0, dtype=np.float64)

        def state(self):
            return self.x.copy()

        def step(self, u, period):
            self.x = _LinearGP().predict(self.x, u)[0]
            return self.state()

    for sigmas in (2.0, 0.0):
        mpc, _ = _controller(sigmas=sigmas)
        roll = run_closed_loop(_Plant(), mpc, np.array([0.3, 0.0]), 0.05, 12)
        path = roll.write(tmp_path / f"roll_{sigmas}.parquet", config={})
        back = Rollout.read(path)
        if sigmas:
            assert roll.tightening_std.shape == (12, 16, 2) and (roll.tightening_std[:, 1:] > 0).all()
            np.testing.assert_array_equal(back.tightening_std, roll.tightening_std)
        else:
            assert roll.tightening_std is None and back.tightening_std is None


def test_the_api_controller_runs_tightened_on_a_learned_model():
    from pipeline import api

    rng = np.random.default_rng(1)
    x, u = rng.uniform(-1, 1, (25, 2)), rng.uniform(-1, 1, (25, 1))
    model = api.fit(x, u, x + 0.05 * np.c_[x[:, 1], u[:, 0]], period=0.05, state_names=["a", "b"],
                    input_names=["u"], restarts=1, max_iter=20)
    mpc = {**api.read_mpc_yaml(api.conf_dir() / "mpc" / "pendulum.yaml"),
           "tightened": {"sigmas": 2.0, "x_lo": [-1.0, -2.0], "x_hi": [1.0, 2.0], "bound_weight": 100.0}}
    ctrl = api.Controller(model, mpc, target=[0.0, 0.0], tightened=True)
    ctrl.step(np.array([0.5, 0.0]))
    assert ctrl.mpc.s.tighten_sigmas == 2.0 and ctrl.last.tightening_std is not None
    assert api.Controller(model, mpc, target=[0.0, 0.0]).mpc.s.tighten_sigmas == 0.0
    with pytest.raises(ValueError, match="LearnedModel"):
        api.Controller(_LinearGP(), mpc, target=[0.0, 0.0], tightened=True)


def test_a_soft_qp_that_fails_its_kkt_check_falls_back_to_the_soft_reference(monkeypatch):
    """The fallback (the Clarabel reference) solves the same soft problem: CVXPY's slack QP."""
    p = _squeezed(random_ltv_instance(np.random.default_rng(1), 3, 2, 10))
    monkeypatch.setattr(CondensedLTVQP, "kkt_residual", staticmethod(lambda *a: np.inf))
    sol = _solve(CondensedLTVQP(3, 2, 10, p.Q, p.R, p.Q_f, soft_weight=10.0), p)
    from pipeline.mpc.condensed import FALLBACK

    assert sol.status == FALLBACK
    x_ref, u_ref, obj = cvxpy_soft(p, 10.0)
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)
    assert sol.objective == pytest.approx(obj, rel=1e-7, abs=1e-9)


def test_lqr_gains_take_a_singular_r_where_b_p_b_is_singular_too():
    A, B = np.eye(2)[None].repeat(3, 0), np.zeros((3, 2, 1))
    K = lqr_gains(A, B, np.eye(2), np.zeros((1, 1)), np.eye(2))
    np.testing.assert_array_equal(K, np.zeros((3, 1, 2)))  # no input authority: the least-norm gain 0
