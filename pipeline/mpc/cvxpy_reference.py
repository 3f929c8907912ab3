"""The same LTV QP as :mod:`pipeline.mpc.qp`, written in CVXPY: the reference formulation.

``rebuild=True`` constructs the problem anew at every call, as the paper's released code
does; tests check that this and the direct OSQP path agree.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np


def solve_ltv_qp_cvxpy(x0, A, B, C, x_ref, Q, R, Q_f, x_lo, x_hi, u_lo, u_hi, solver: str = "OSQP",
                       **solver_options) -> tuple[np.ndarray, np.ndarray, float, str]:
    """Build and solve min Σ (x_k − r)ᵀQ(x_k − r) + u_kᵀRu_k + (x_N − r)ᵀQ_f(x_N − r) s.t. the LTV model.

    Returns (x (N+1, nx), u (N, nu), objective, status). Infinite bounds are left out.
    """
    N, nx = A.shape[0], A.shape[1]
    nu = B.shape[2]
    x = cp.Variable((N + 1, nx))
    u = cp.Variable((N, nu))
    cons = [x[0] == x0]
    cost = 0
    for k in range(N):
        cons.append(x[k + 1] == A[k] @ x[k] + B[k] @ u[k] + C[k])
        cost += cp.quad_form(x[k] - x_ref, Q) + cp.quad_form(u[k], R)
        cons += _box(u[k], u_lo[k], u_hi[k])
        if k > 0:
            cons += _box(x[k], x_lo[k], x_hi[k])
    cons += _box(x[N], x_lo[N], x_hi[N])
    cost += cp.quad_form(x[N] - x_ref, Q_f)
    problem = cp.Problem(cp.Minimize(cost), cons)
    problem.solve(solver=solver, **solver_options)
    return x.value, u.value, float(problem.value), str(problem.status)


def _box(var, lo, hi) -> list:
    out = []
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    idx_lo, idx_hi = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    if idx_lo.size:
        out.append(var[idx_lo] >= lo[idx_lo])
    if idx_hi.size:
        out.append(var[idx_hi] <= hi[idx_hi])
    return out


class CvxpyLTVQP:
    """Drop-in for :class:`pipeline.mpc.qp.LTVQP` that rebuilds the CVXPY problem at every solve."""

    def __init__(self, nx, nu, horizon, Q, R, Q_f, settings=None):
        self.nx, self.nu, self.N = nx, nu, horizon
        self.Q, self.R, self.Q_f = (np.asarray(m, dtype=np.float64) for m in (Q, R, Q_f))
        self.options = {} if settings is None else {
            "eps_abs": settings.eps_abs, "eps_rel": settings.eps_rel, "max_iter": settings.max_iter,
            "polish": settings.polish, "adaptive_rho_interval": settings.adaptive_rho_interval}

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None):
        from pipeline.mpc.qp import QPSolution

        x, u, obj, status = solve_ltv_qp_cvxpy(x0, A, B, C, x_ref, self.Q, self.R, self.Q_f, x_lo, x_hi,
                                               u_lo, u_hi, solver="OSQP", **self.options)
        status = {"optimal": "solved", "optimal_inaccurate": "solved inaccurate"}.get(status, status)
        if x is None:
            x, u = np.full((self.N + 1, self.nx), np.nan), np.full((self.N, self.nu), np.nan)
        return QPSolution(x=x, u=u, status=status, iterations=-1, objective=obj)
