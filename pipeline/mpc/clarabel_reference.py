"""A tight reference solve of the LTV-MPC QP: written out afresh for Clarabel (interior point).

The QP of :mod:`pipeline.mpc.qp` over z = [x_0, …, x_N, u_0, …, u_{N−1}]:

    min ½ zᵀ P z + qᵀ z,   P = blkdiag(2Q, …, 2Q, 2Q_f, 2R, …, 2R),   q = −2 [Q r; …; Q_f r; 0]
    s.t. x_0 = x̂,  x_{k+1} − A_k x_k − B_k u_k = C_k                      (zero cone)
         z_i ≤ hi_i,  −z_i ≤ −lo_i   for every finite bound, k ≥ 1 for the states (x_0 is fixed)

With ``soft_weight`` μ the state bounds are soft (quadratic penalty, as in
:mod:`pipeline.mpc.condensed`): one slack e_i per bounded state row, lo_i ≤ x_i − e_i ≤ hi_i, and
μ Σ e_i² added to the cost (z grows by the slacks; the input bounds stay hard).

Built from scratch at every call (no state carried between solves, no shared code with the
forms), so it is the yardstick the fast forms are checked against step by step. The interior
point stops just inside the bounds (2e-7 off an active input bound at 1e-12 tolerances, and 1e-12
does not always converge), so its solution is then polished: the KKT system of the constraints it
found active is solved directly, and the polished point is kept when it is feasible with
non-negative multipliers (the exact optimum, P being positive definite in u).
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

TOLERANCE = 1e-10  # Clarabel's gap and feasibility tolerances (defaults 1e-8)
# The polish's guesses of the active set: an inequality this close to its bound (relative) is
# taken as active; the first guess whose KKT solve verifies is kept (a strictly convex QP has one
# KKT point, so any verified guess gives the optimum). 1e-6 alone was refused on 4 of 399 bench
# states (a bound within 1e-6 that was not active, or an active one just outside it).
ACTIVE = (1e-6, 1e-8, 1e-4, 1e-10, 1e-3)
FEASIBLE = 1e-9  # the polished point's allowed KKT residual and bound violation (relative)
# and its multipliers' allowed wrong sign, relative to the largest: an inactive bound taken as
# active shows as a negative multiplier, which a looser guess (1e-4) can bring next to multipliers
# of 1e4; at 1e-7 such a point (5e-5 off) passed, at 1e-10 it is refused (tests/test_clarabel_polish.py)
MULTIPLIER = 1e-10
SOLVED = ("solved", "solved (interior point)")  # statuses with a usable reference solution


def solve_ltv_qp_clarabel(x0, A, B, C, x_ref, Q, R, Q_f, x_lo, x_hi, u_lo, u_hi, soft_weight=None):
    """Solve the QP above; returns (x (N+1, nx), u (N, nu), objective, status).

    ``status`` is "solved" (polished), "solved (interior point)" (the polish was refused) or
    Clarabel's own status; ``objective`` includes the constant Σ rᵀQr + rᵀQ_f r (the stated cost)
    and, with ``soft_weight``, the slacks' penalty.
    """
    A, B, C = (np.asarray(m, dtype=np.float64) for m in (A, B, C))
    N, nx, nu = A.shape[0], A.shape[1], B.shape[2]
    n_x, n = (N + 1) * nx, (N + 1) * nx + N * nu
    Q, R, Q_f, r = (np.asarray(m, dtype=np.float64) for m in (Q, R, Q_f, x_ref))
    P = sp.block_diag([sp.kron(sp.eye(N), 2 * Q), 2 * Q_f, sp.kron(sp.eye(N), 2 * R)], format="csc")
    q = np.concatenate([np.tile(-2 * Q @ r, N), -2 * Q_f @ r, np.zeros(N * nu)])
    # Equalities: [I 0 …; −A_0 I …] x − [0; B_0; …] u = [x̂; C_0; …].
    Ax = sp.eye(n_x, format="lil")
    for k in range(N):
        Ax[(k + 1) * nx:(k + 2) * nx, k * nx:(k + 1) * nx] = -A[k]
    Au = sp.lil_matrix((n_x, N * nu))
    for k in range(N):
        Au[(k + 1) * nx:(k + 2) * nx, k * nu:(k + 1) * nu] = -B[k]
    eq = sp.hstack([Ax.tocsc(), Au.tocsc()])
    b_eq = np.concatenate([np.asarray(x0, dtype=np.float64), C.reshape(-1)])
    lo = np.concatenate([np.full(nx, -np.inf), np.asarray(x_lo, dtype=np.float64)[1:].reshape(-1),
                         np.asarray(u_lo, dtype=np.float64).reshape(-1)])
    hi = np.concatenate([np.full(nx, np.inf), np.asarray(x_hi, dtype=np.float64)[1:].reshape(-1),
                         np.asarray(u_hi, dtype=np.float64).reshape(-1)])
    eye = sp.eye(n, format="csr")
    if soft_weight is not None:  # slacks e (one per bounded state row): bound x − e, cost μ e²
        soft = np.flatnonzero((np.isfinite(lo) | np.isfinite(hi))[:n_x])
        n_e = soft.size
        P = sp.block_diag([P, sp.eye(n_e) * (2.0 * float(soft_weight))], format="csc")
        q = np.concatenate([q, np.zeros(n_e)])
        eq = sp.hstack([eq, sp.csc_matrix((eq.shape[0], n_e))])
        minus_e = sp.csr_matrix((-np.ones(n_e), (soft, np.arange(n_e))), shape=(n, n_e))
        eye = sp.hstack([eye, minus_e], format="csr")  # the bound rows read x − e (u unchanged)
    upper, lower = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    ineq = sp.vstack([eye[upper], -eye[lower]])
    b_ineq = np.concatenate([hi[upper], -lo[lower]])
    cones = [clarabel.ZeroConeT(eq.shape[0])]
    if ineq.shape[0]:
        cones.append(clarabel.NonnegativeConeT(ineq.shape[0]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = TOLERANCE
    data = (sp.triu(P, format="csc"), q, sp.vstack([eq, ineq], format="csc"), np.concatenate([b_eq, b_ineq]), cones)
    solution = clarabel.DefaultSolver(*data, settings).solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):  # 1e-10 can stall: Clarabel's defaults
        settings.tol_gap_abs, settings.tol_gap_rel, settings.tol_feas = 1e-8, 1e-8, 1e-8
        solution = clarabel.DefaultSolver(*data, settings).solve()
    z = np.asarray(solution.x, dtype=np.float64)
    status = str(solution.status)
    if status in ("Solved", "AlmostSolved"):
        polished = _polish(P, q, eq, b_eq, ineq.tocsr(), b_ineq, z)
        z, status = (polished, "solved") if polished is not None else (z, "solved (interior point)")
    constant = N * float(r @ Q @ r) + float(r @ Q_f @ r)
    objective = 0.5 * float(z @ (P @ z)) + float(q @ z) + constant
    return z[:n_x].reshape(N + 1, nx), z[n_x:n].reshape(N, nu), objective, status


def _polish(P, q, eq, b_eq, ineq, b_ineq, z):
    """The optimum on the active set of ``z``, for the first of the :data:`ACTIVE` thresholds
    whose solve verifies (:func:`_polish_on`); None if none does."""
    slack = b_ineq - ineq @ z
    tried = set()
    for threshold in ACTIVE:
        active = np.flatnonzero(slack <= threshold * np.maximum(1.0, np.abs(b_ineq)))
        if tuple(active) in tried:
            continue
        tried.add(tuple(active))
        polished = _polish_on(P, q, eq, b_eq, ineq, b_ineq, active)
        if polished is not None:
            return polished
    return None


def _polish_on(P, q, eq, b_eq, ineq, b_ineq, active):
    """Solve [P Eᵀ; E 0][z; λ] = [−q; b_E] with E the equalities and the ``active`` inequalities;
    None unless the solution is feasible with λ_ineq ≥ 0."""
    E = sp.vstack([eq, ineq[active]], format="csc")
    b_E = np.concatenate([b_eq, b_ineq[active]])
    n, m = P.shape[0], E.shape[0]
    kkt = np.block([[P.toarray(), E.T.toarray()], [E.toarray(), np.zeros((m, m))]])
    rhs = np.concatenate([-q, b_E])
    # least squares: a dependent active set (an input and the state it drives both at their
    # bounds) leaves λ non-unique but z unique, P being positive definite on E's null space
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    z_new, lam = sol[:n], sol[n + eq.shape[0]:]
    scale = max(1.0, float(np.abs(b_ineq).max(initial=0.0)))
    if np.abs(kkt @ sol - rhs).max() > FEASIBLE * max(scale, float(np.abs(rhs).max())):
        return None
    if (ineq @ z_new - b_ineq).max(initial=-1.0) > FEASIBLE * scale:
        return None
    if (lam < -MULTIPLIER * max(1.0, float(np.abs(lam).max(initial=0.0)))).any():
        return None
    return z_new
