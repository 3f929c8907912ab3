"""The LTV-MPC quadratic program, built once for OSQP with a fixed sparsity pattern.

Decision vector z = [x_0, …, x_N, u_0, …, u_{N−1}].  The QP is

    min  Σ_{k<N} (x_k − r)ᵀ Q (x_k − r) + u_kᵀ R u_k + (x_N − r)ᵀ Q_f (x_N − r)
    s.t. x_0 = x̂,   x_{k+1} = A_k x_k + B_k u_k + C_k,
         x_lo,k ≤ x_k ≤ x_hi,k (k ≥ 1),   u_lo,k ≤ u_k ≤ u_hi,k

(per-step bounds carry the trust region).  A_k and B_k occupy dense blocks of the
constraint matrix whatever their values, so updating them changes numbers only and
OSQP's factorisation pattern never changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp


@dataclass(frozen=True)
class QPSettings:
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 20000
    polish: bool = True
    polish_refine_iter: int = 10  # iterative refinement of the polished solution (OSQP's default 3)
    # Residuals checked every 10 iterations (OSQP's default 25): the segway's condensed QP stops
    # after a median 30 iterations instead of 50, with the same polished solution.
    check_termination: int = 10
    # A fixed interval: OSQP's default (0) adapts ρ on wall-clock time, which is not repeatable.
    adaptive_rho_interval: int = 25


@dataclass
class QPSolution:
    x: np.ndarray  # (N+1, nx)
    u: np.ndarray  # (N, nu)
    status: str
    iterations: int
    objective: float


class QPDataRejected(ValueError):
    """The QP data cannot be handed to the solver (bounds crossed, a non-finite number, a wrong
    length); OSQP itself would print an error, keep the previous data and report "solved"."""


def contiguous(name: str, values, size: int) -> np.ndarray:
    """``values`` as a C-contiguous float64 vector of ``size`` entries.

    osqp 1.1 copies its arrays at ``setup`` but reads the buffer of an ``update`` argument as if
    it were contiguous: a strided view (a column of a matrix) is read as the wrong numbers.
    Every array handed to OSQP goes through here.
    """
    out = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if out.size != size:
        raise QPDataRejected(f"{name} has {out.size} entries, the QP needs {size}")
    return out


def check_qp_data(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, *matrices: tuple[str, np.ndarray]) -> None:
    """Raise :class:`QPDataRejected` unless q and the matrix values are finite and lo ≤ hi
    (±inf allowed in the bounds, NaN nowhere): the checks OSQP's update makes, named."""
    for name, values in (("q", q), *matrices):
        if not np.isfinite(values).all():
            raise QPDataRejected(f"{name} holds {int((~np.isfinite(values)).sum())} non-finite entries")
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise QPDataRejected("a bound is NaN")
    crossed = np.flatnonzero(lo > hi)
    if crossed.size:
        i = int(crossed[0])
        raise QPDataRejected(f"{crossed.size} lower bounds exceed their upper bounds (row {i}: {lo[i]:g} > {hi[i]:g})")


def update_osqp(solver: osqp.OSQP, *, q, lo, hi, Px=None, Ax=None, n_P: int = 0, n_A: int = 0) -> None:
    """Check this step's data, then hand contiguous copies to ``solver.update``."""
    n, m = solver.n, solver.m
    data = {"q": contiguous("q", q, n), "l": contiguous("l", lo, m), "u": contiguous("u", hi, m)}
    matrices = []
    if Px is not None:
        data["Px"] = contiguous("P values", Px, n_P)
        matrices.append(("P", data["Px"]))
    if Ax is not None:
        data["Ax"] = contiguous("A values", Ax, n_A)
        matrices.append(("A", data["Ax"]))
    check_qp_data(data["q"], data["l"], data["u"], *matrices)
    solver.update(**data)


def warm_start_osqp(solver: osqp.OSQP, x) -> None:
    solver.warm_start(x=contiguous("warm start", x, solver.n))


def osqp_settings(settings: QPSettings) -> dict:
    """OSQP's setup keywords for ``settings`` (warm starting on, infeasibility tests tight)."""
    return {"verbose": False, "eps_abs": settings.eps_abs, "eps_rel": settings.eps_rel,
            "max_iter": settings.max_iter, "polishing": settings.polish,
            "polish_refine_iter": settings.polish_refine_iter, "warm_starting": True,
            "check_termination": settings.check_termination,
            "adaptive_rho_interval": settings.adaptive_rho_interval, "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9}


REJECTED = "data rejected"  # status prefix of a QP whose data was refused before solving


def nan_solution(status: str, N: int, nx: int, nu: int) -> QPSolution:
    """A NaN plan with ``status``: what a step returns when no QP was solved."""
    return QPSolution(x=np.full((N + 1, nx), np.nan), u=np.full((N, nu), np.nan), status=status, iterations=0,
                      objective=float("nan"))


def rejected_solution(exc: QPDataRejected, N: int, nx: int, nu: int) -> QPSolution:
    """A NaN plan whose status names why the data was refused (never a "solved" status)."""
    return nan_solution(f"{REJECTED}: {exc}", N, nx, nu)


class LTVQP:
    """The QP above for horizon N; call :meth:`solve` with this step's numbers."""

    def __init__(self, nx: int, nu: int, horizon: int, Q: np.ndarray, R: np.ndarray, Q_f: np.ndarray,
                 settings: QPSettings = QPSettings(), soft_weight: float | None = None):
        if soft_weight is not None:
            raise ValueError("the sparse OSQP form takes hard state bounds only: soft ones need qp_form=condensed")
        self.soft_weight = None
        self.nx, self.nu, self.N = nx, nu, horizon
        N = horizon
        self.n_x_vars, self.n_vars = (N + 1) * nx, (N + 1) * nx + N * nu
        self.Q, self.R, self.Q_f = (np.asarray(m, dtype=np.float64) for m in (Q, R, Q_f))
        P = sp.block_diag([sp.kron(sp.eye(N), 2 * self.Q), 2 * self.Q_f, sp.kron(sp.eye(N), 2 * self.R)],
                          format="csc")
        self._P = sp.triu(P, format="csc")
        self._build_constraint_pattern()
        self._solver = osqp.OSQP()
        ones_a, ones_b = np.ones((N, nx, nx)), np.ones((N, nx, nu))  # non-zero: no pruning
        n_con = self._A.shape[0]
        self._solver.setup(P=self._P, q=np.zeros(self.n_vars), A=self._constraint(ones_a, ones_b),
                           l=-np.ones(n_con), u=np.ones(n_con), **osqp_settings(settings))

    def _build_constraint_pattern(self) -> None:
        """COO triplets for [dynamics rows; identity rows] and the map COO → CSC data order."""
        nx, nu, N = self.nx, self.nu, self.N
        rows, cols = [], []
        # x_0 = x̂ and −x_{k+1} (dynamics right-hand side is −C_k).
        for k in range(N + 1):
            rows.append(k * nx + np.arange(nx))
            cols.append(k * nx + np.arange(nx))
        self._n_fixed = (N + 1) * nx
        # A_k blocks (rows of x_{k+1}, columns of x_k), then B_k blocks.
        ii, jj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        for k in range(N):
            rows.append(((k + 1) * nx + ii).ravel())
            cols.append((k * nx + jj).ravel())
        ii, jj = np.meshgrid(np.arange(nx), np.arange(nu), indexing="ij")
        for k in range(N):
            rows.append(((k + 1) * nx + ii).ravel())
            cols.append((self.n_x_vars + k * nu + jj).ravel())
        n_dyn = (N + 1) * nx
        rows.append(n_dyn + np.arange(self.n_vars))
        cols.append(np.arange(self.n_vars))
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        order = np.arange(1, rows.size + 1, dtype=np.float64)
        pattern = sp.csc_matrix((order, (rows, cols)), shape=(n_dyn + self.n_vars, self.n_vars))
        self._csc_from_coo = pattern.data.astype(np.int64) - 1
        self._A = pattern
        self._n_dyn = n_dyn

    def _constraint_values(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        nx = self.nx
        fixed = np.concatenate([np.ones(nx), -np.ones(self.N * nx)])
        coo = np.concatenate([fixed, A.reshape(-1), B.reshape(-1), np.ones(self.n_vars)])
        return coo[self._csc_from_coo]

    def _constraint(self, A: np.ndarray, B: np.ndarray) -> sp.csc_matrix:
        M = self._A.copy()
        M.data = self._constraint_values(A, B)
        return M

    def solve(self, x0: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray, x_ref: np.ndarray,
              x_lo: np.ndarray, x_hi: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray,
              warm: tuple[np.ndarray, np.ndarray] | None = None) -> QPSolution:
        """Solve with A (N, nx, nx), B (N, nx, nu), C (N, nx); bounds (N+1, nx) and (N, nu)."""
        N, nx = self.N, self.nx
        q = np.concatenate([
            np.tile(-2 * self.Q @ x_ref, N), -2 * self.Q_f @ x_ref, np.zeros(N * self.nu)])
        eq = np.concatenate([x0, -C.reshape(-1)])
        free = np.full(nx, np.inf)  # x_0 is fixed by the equality: its bounds are not constraints
        lo = np.concatenate([eq, -free, x_lo[1:].reshape(-1), u_lo.reshape(-1)])
        hi = np.concatenate([eq, free, x_hi[1:].reshape(-1), u_hi.reshape(-1)])
        ax = self._constraint_values(A, B)
        try:
            update_osqp(self._solver, q=q, lo=lo, hi=hi, Ax=ax, n_A=ax.size)
        except QPDataRejected as exc:
            return rejected_solution(exc, N, nx, self.nu)
        if warm is not None:  # primal only: shifting the multipliers too measured slower
            warm_start_osqp(self._solver, np.concatenate([warm[0].reshape(-1), warm[1].reshape(-1)]))
        result = self._solver.solve(raise_error=False)
        status = result.info.status
        z = result.x if result.x is not None else np.full(self.n_vars, np.nan)
        objective = float(result.info.obj_val) + float(N * (x_ref @ self.Q @ x_ref) + x_ref @ self.Q_f @ x_ref)
        return QPSolution(x=z[: self.n_x_vars].reshape(N + 1, nx), u=z[self.n_x_vars:].reshape(N, self.nu),
                          status=str(status), iterations=int(result.info.iter), objective=objective)
