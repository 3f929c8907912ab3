"""The OSQP LTV-MPC QP against an independent CVXPY (Clarabel) formulation."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from conftest import random_ltv_instance

from pipeline.mpc.qp import LTVQP, QPSettings

# Tight OSQP settings (polished): the active set is then exact and the primal solution agrees
# with Clarabel's interior point (measured over CASES: max 5.4e-7 on x, u; 1.2e-9 relative on the
# objective, the same with the default 1e-6 tolerances); 1e-4 on
# x, u and 1e-5 relative on the objective leave plenty of margin without hiding a wrong model.
TIGHT = QPSettings(eps_abs=1e-8, eps_rel=1e-8, max_iter=50000, polish=True)
X_TOL, U_TOL, OBJ_RTOL = 1e-4, 1e-4, 1e-5


def cvxpy_solve(p):
    """The QP of pipeline.mpc.qp written out directly in CVXPY; returns (x, u, objective)."""
    x = cp.Variable((p.N + 1, p.nx))
    u = cp.Variable((p.N, p.nu))
    cost = sum(cp.quad_form(x[k] - p.x_ref, p.Q) + cp.quad_form(u[k], p.R) for k in range(p.N))
    cost += cp.quad_form(x[p.N] - p.x_ref, p.Q_f)
    cons = [x[0] == p.x0]
    for k in range(p.N):
        cons.append(x[k + 1] == p.A[k] @ x[k] + p.B[k] @ u[k] + p.C[k])
        cons += [u[k] >= p.u_lo[k], u[k] <= p.u_hi[k]]
    for k in range(p.N + 1):
        for i in range(p.nx):
            if np.isfinite(p.x_lo[k, i]):
                cons.append(x[k, i] >= p.x_lo[k, i])
            if np.isfinite(p.x_hi[k, i]):
                cons.append(x[k, i] <= p.x_hi[k, i])
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL, prob.status
    return x.value, u.value, prob.value


def ltvqp_solve(p, qp: LTVQP | None = None, **kw):
    qp = qp or LTVQP(p.nx, p.nu, p.N, p.Q, p.R, p.Q_f, TIGHT)
    return qp.solve(p.x0, p.A, p.B, p.C, p.x_ref, p.x_lo, p.x_hi, p.u_lo, p.u_hi, **kw)


def assert_same_solution(sol, ref):
    x_ref, u_ref, obj_ref = ref
    assert sol.status == "solved"
    np.testing.assert_allclose(sol.x, x_ref, rtol=0, atol=X_TOL)
    np.testing.assert_allclose(sol.u, u_ref, rtol=0, atol=U_TOL)
    assert sol.objective == pytest.approx(obj_ref, rel=OBJ_RTOL)


CASES = [(2, 1, 5, 0), (2, 1, 10, 1), (3, 2, 7, 2), (4, 1, 8, 3), (4, 2, 10, 4), (3, 1, 6, 5)]


@pytest.mark.parametrize(("nx", "nu", "N", "seed"), CASES)
def test_ltvqp_matches_cvxpy(nx, nu, N, seed):
    p = random_ltv_instance(np.random.default_rng(seed), nx, nu, N)
    ref = cvxpy_solve(p)
    sol = ltvqp_solve(p)
    assert_same_solution(sol, ref)
    # the instance is not trivial: some input or state bound is active at the optimum
    active_u = np.isclose(np.abs(ref[1]), p.u_hi, atol=1e-6)
    active_x = np.isclose(ref[0], p.x_lo, atol=1e-6) | np.isclose(ref[0], p.x_hi, atol=1e-6)
    assert active_u.any() or active_x.any()
    # the objective is the stated cost of the returned plan
    cost = sum((sol.x[k] - p.x_ref) @ p.Q @ (sol.x[k] - p.x_ref) + sol.u[k] @ p.R @ sol.u[k] for k in range(N))
    cost += (sol.x[N] - p.x_ref) @ p.Q_f @ (sol.x[N] - p.x_ref)
    assert sol.objective == pytest.approx(cost, rel=1e-6)


def test_ltvqp_active_state_bound():
    """A cap just under the unconstrained optimum's peak must bind, and both solvers agree."""
    p = random_ltv_instance(np.random.default_rng(7), 2, 1, 6)
    p.x_lo[:] = -np.inf
    p.x_hi[:] = np.inf
    free_x, _, free_obj = cvxpy_solve(p)
    k = 1 + int(np.argmax(free_x[1:, 0]))
    p.x_hi[1:, 0] = free_x[k, 0] - 0.02
    ref = cvxpy_solve(p)
    assert np.any(np.isclose(ref[0][1:, 0], p.x_hi[1, 0], atol=1e-6))
    assert ref[2] > free_obj
    assert_same_solution(ltvqp_solve(p), ref)


def test_ltvqp_sparsity_pattern_does_not_matter():
    """A_k, B_k with exact zeros in some steps and not in others, solved by one LTVQP instance.

    The OSQP matrix is set up once with dense blocks; zero entries must update the values,
    not the pattern, and results must equal a fresh solve of each instance.
    """
    def zeros(A, B):
        A[1] = np.diag(np.diag(A[1]))  # diagonal
        A[3] = 0.0  # all zero
        A[4][0, :] = 0.0
        B[2][:, 1] = 0.0
        B[5] = 0.0

    p = random_ltv_instance(np.random.default_rng(8), 3, 2, 8, edit=zeros)
    assert (p.A[3] == 0).all() and (p.A[0] != 0).all() and (p.B[5] == 0).all()
    qp = LTVQP(p.nx, p.nu, p.N, p.Q, p.R, p.Q_f, TIGHT)
    dense = random_ltv_instance(np.random.default_rng(8), 3, 2, 8)  # same numbers without the zeros
    assert_same_solution(ltvqp_solve(dense, qp), cvxpy_solve(dense))
    sparse_ref = cvxpy_solve(p)
    sol = ltvqp_solve(p, qp)
    assert_same_solution(sol, sparse_ref)
    # and the zeros really act: x_4 = C_3 + B_3 u_3 exactly (A_3 = 0)
    np.testing.assert_allclose(sol.x[4], p.B[3] @ sol.u[3] + p.C[3], atol=1e-6)
    # back to dense numbers on the same solver
    assert_same_solution(ltvqp_solve(dense, qp), cvxpy_solve(dense))


def test_ltvqp_reuse_and_warm_start():
    """One solver instance across different instances (the MPC use) equals fresh solves."""
    qp = LTVQP(2, 1, 6, np.diag([1.0, 0.1]), np.diag([0.01]), np.diag([100.0, 10.0]), TIGHT)
    rng = np.random.default_rng(9)
    for _ in range(3):
        p = random_ltv_instance(rng, 2, 1, 6)
        p.Q, p.R, p.Q_f = qp.Q, qp.R, qp.Q_f
        ref = cvxpy_solve(p)
        assert_same_solution(ltvqp_solve(p, qp), ref)
        warm = (ref[0] + 0.3, ref[1] * 0.0)
        assert_same_solution(ltvqp_solve(p, qp, warm=warm), ref)


def test_ltvqp_default_settings_are_close():
    """The MPC's default tolerances (1e-6) still give the CVXPY optimum to ~1e-4."""
    p = random_ltv_instance(np.random.default_rng(10), 2, 1, 10)
    sol = ltvqp_solve(p, LTVQP(p.nx, p.nu, p.N, p.Q, p.R, p.Q_f, QPSettings()))
    assert_same_solution(sol, cvxpy_solve(p))


def test_ltvqp_infeasible_is_reported():
    p = random_ltv_instance(np.random.default_rng(11), 2, 1, 5)
    p.x_lo[2], p.x_hi[2] = 50.0, 51.0  # unreachable with |u| ≤ 0.25 from |x0| ≤ 1
    sol = ltvqp_solve(p)
    assert "infeasible" in sol.status, sol.status


@pytest.mark.parametrize(("nx", "nu", "N", "seed"), CASES)
def test_clarabel_reference_matches_cvxpy(nx, nu, N, seed):
    """The step-by-step yardstick (pipeline.mpc.clarabel_reference, written out for Clarabel and
    polished on its active set) against the CVXPY formulation: the same optimum."""
    from pipeline.mpc.clarabel_reference import solve_ltv_qp_clarabel

    p = random_ltv_instance(np.random.default_rng(seed), nx, nu, N)
    x, u, obj, status = solve_ltv_qp_clarabel(p.x0, p.A, p.B, p.C, p.x_ref, p.Q, p.R, p.Q_f, p.x_lo, p.x_hi,
                                              p.u_lo, p.u_hi)
    x_ref, u_ref, obj_ref = cvxpy_solve(p)
    assert status == "solved"  # the polished optimum, not the interior point
    np.testing.assert_allclose(u, u_ref, atol=1e-6)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert obj == pytest.approx(obj_ref, rel=1e-8)
    assert (u <= p.u_hi + 1e-12).all() and (u >= p.u_lo - 1e-12).all()  # exactly on or inside the boxes
