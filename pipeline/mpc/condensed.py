"""The LTV-MPC QP with the states eliminated (condensed), solved by DAQP's dual active set.

With x_{k+1} = A_k x_k + B_k u_k + C_k from x_0 = x̂, the states are affine in U = [u_0; …]:
X = s + Γ U, where s_k is the free response (s_0 = x̂, s_{k+1} = A_k s_k + C_k) and Γ is block
lower-triangular (Γ_{k+1, j} = A_k Γ_{k, j} for j < k, Γ_{k+1, k} = B_k). The cost of
:mod:`pipeline.mpc.qp` becomes

    ½ Uᵀ P U + qᵀ U,   P = 2 (Γᵀ Q̄ Γ + R̄),   q = 2 Γᵀ Q̄ (s − r̄),

under u_lo ≤ U ≤ u_hi (DAQP's simple bounds) and, for the state coordinates k ≥ 1 with a finite
bound, x_lo − s ≤ Γ U ≤ x_hi − s (its general rows).

Why DAQP and not OSQP: over a long horizon of an unstable system P is ill-conditioned, and ADMM
stops at its tolerances far from the optimum (OSQP on this QP was off by up to 5.9 of ±6 in the
first input on the segway at N = 40, 0.02 at N = 20, with the strided-``q`` bug fixed). A dual
active-set method solves the KKT system of the active set exactly, so the first input agrees with
a tight Clarabel solve to ~1e-7 (tests/test_qp_replay.py), and warm-started from the previous
step's active set (DAQP keeps it in its workspace) it needs a handful of iterations.
"""

from __future__ import annotations

import daqp
import numpy as np

from pipeline.mpc.qp import QPDataRejected, QPSettings, QPSolution, check_qp_data, contiguous, rejected_solution

DAQP_OPTIMAL = (1, 2)  # DAQP exit flags with a solution: optimal, optimal with soft constraints


class CondensedLTVQP:
    """Drop-in for :class:`pipeline.mpc.qp.LTVQP` (same ``solve`` signature and result).

    ``settings.max_iter`` caps DAQP's active-set iterations; the OSQP tolerances do not apply.
    """

    def __init__(self, nx: int, nu: int, horizon: int, Q: np.ndarray, R: np.ndarray, Q_f: np.ndarray,
                 settings: QPSettings = QPSettings()):
        self.nx, self.nu, self.N = nx, nu, horizon
        self.settings = settings
        self.Q, self.R, self.Q_f = (np.asarray(m, dtype=np.float64) for m in (Q, R, Q_f))
        if not (np.allclose(self.Q, np.diag(np.diag(self.Q))) and np.allclose(self.Q_f, np.diag(np.diag(self.Q_f)))):
            raise ValueError("CondensedLTVQP needs diagonal state weights")
        self.q_bar = np.concatenate([np.diag(self.Q)] * horizon + [np.diag(self.Q_f)])  # ((N+1)·nx,)
        self._two_q_bar = 2 * self.q_bar[:, None]
        self._two_R_bar = 2 * np.kron(np.eye(horizon), self.R)
        self._bounds_seen: tuple | None = None
        self._model: daqp.Model | None = None
        self._rows: np.ndarray | None = None  # the state rows the DAQP workspace was set up with
        k = np.arange(horizon)
        # (k, row i, column k·nu + j) of B_k in the forcing [B_k in block k | C_k]
        self._b_block = (k[:, None, None], np.arange(nx)[None, :, None], (k[:, None] * nu + np.arange(nu))[:, None, :])
        self._forcing = np.zeros((horizon, nx, horizon * nu + 1))
        self._aug = np.zeros((horizon + 1, nx, horizon * nu + 1))  # [Γ_k | s_k], row block 0 = [0 | x̂]

    def _finite_rows(self, x_lo: np.ndarray, x_hi: np.ndarray) -> np.ndarray:
        """Flat indices k·nx + i (k ≥ 1) of the states with a finite bound; recomputed only when
        other bound arrays come in (the controller passes the same ones while no trust region is set)."""
        if self._bounds_seen is None or self._bounds_seen[0] is not x_lo or self._bounds_seen[1] is not x_hi:
            finite = np.flatnonzero(np.isfinite(x_lo.reshape(-1)) | np.isfinite(x_hi.reshape(-1)))
            self._bounds_seen = (x_lo, x_hi, finite[finite >= self.nx])  # x_0 is fixed
        return self._bounds_seen[2]

    def condense(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi):
        """(P, q, constant, Γ, s, finite rows, lo, hi) of the condensed QP; lo, hi stack the input
        boxes and the finite state rows' bounds minus the free response."""
        nx, nu, N = self.nx, self.nu, self.N
        # [Γ_k | s_k] in one recursion: [Γ | s]_{k+1} = A_k [Γ | s]_k + [B_k in block k | C_k].
        forcing, aug = self._forcing, self._aug  # their zero blocks stay zero
        forcing[self._b_block] = B
        forcing[:, :, -1] = C
        aug[0, :, -1] = x0
        for k in range(N):
            np.matmul(A[k], aug[k], out=aug[k + 1])
            aug[k + 1] += forcing[k]
        flat = aug.reshape((N + 1) * nx, N * nu + 1)
        G, s_flat = flat[:, :-1], flat[:, -1].copy()
        flat[:, -1] -= np.tile(x_ref, N + 1)  # [Γ | s − r̄]
        # One product gives P − 2R̄ = 2 Γᵀ Q̄ Γ, q = 2 Γᵀ Q̄ (s − r̄) and twice the constant (s − r̄)ᵀ Q̄ (s − r̄).
        gram = flat.T @ (flat * self._two_q_bar)
        P = gram[:-1, :-1] + self._two_R_bar
        q = np.ascontiguousarray(gram[:-1, -1])  # a column view is strided: see qp.contiguous
        constant = 0.5 * float(gram[-1, -1])
        finite = self._finite_rows(x_lo, x_hi)
        flat_lo, flat_hi = x_lo.reshape(-1), x_hi.reshape(-1)
        lo = np.concatenate([u_lo.reshape(-1), flat_lo[finite] - s_flat[finite]])
        hi = np.concatenate([u_hi.reshape(-1), flat_hi[finite] - s_flat[finite]])
        return P, q, constant, G, s_flat, finite, lo, hi

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None) -> QPSolution:
        """As :meth:`pipeline.mpc.qp.LTVQP.solve`; ``warm`` is not used (DAQP keeps its active set)."""
        nx, nu, N = self.nx, self.nu, self.N
        P, q, constant, G, s_flat, finite, lo, hi = self.condense(x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi)
        try:
            U, status, iterations = self._solve_dense(P, q, G[finite], lo, hi, finite)
        except QPDataRejected as exc:
            self._rows = None  # set up afresh on the next good data
            return rejected_solution(exc, N, nx, nu)
        U = U if U is not None else np.full(N * nu, np.nan)
        X = (s_flat + G @ U).reshape(N + 1, nx)
        objective = 0.5 * float(U @ P @ U) + float(q @ U) + constant
        return QPSolution(x=X, u=U.reshape(N, nu), status=status, iterations=iterations, objective=objective)

    def _solve_dense(self, P, q, G_rows, lo, hi, finite):
        """min ½UᵀPU + qᵀU s.t. lo ≤ [I; G_rows] U ≤ hi; returns (U or None, status, iterations)."""
        m = self.N * self.nu + len(finite)
        # Contiguous copies: DAQP keeps the buffers it is handed, and the controller's are read-only.
        H, f, G = (np.array(a, dtype=np.float64, order="C") for a in (P, q, G_rows))
        lo, hi = np.array(contiguous("l", lo, m)), np.array(contiguous("u", hi, m))
        check_qp_data(f, lo, hi, ("P", H), ("G", G))
        if self._model is None or self._rows is None or not np.array_equal(finite, self._rows):
            self._model = daqp.Model()
            flag, _ = self._model.setup(H, f, G, hi, lo)
            if flag < 0:
                return None, f"DAQP setup failed ({_daqp_status(flag)})", 0
            self._model.settings = {"iter_limit": int(self.settings.max_iter)}
            self._rows = finite
        else:
            self._model.update(H=H, f=f, A=G if len(finite) else None, bupper=hi, blower=lo)
        U, _, flag, info = self._model.solve()
        if flag not in DAQP_OPTIMAL:
            return None, _daqp_status(flag), int(info["iterations"])
        return np.asarray(U, dtype=np.float64), "solved", int(info["iterations"])


def _daqp_status(flag: int) -> str:
    """DAQP's exit flag as a status string (https://darnstrom.github.io/daqp/parameters)."""
    return {-1: "primal infeasible", -2: "cycling detected", -3: "unbounded", -4: "maximum iterations reached",
            -5: "non-convex", -6: "initial active set overdetermined"}.get(flag, f"DAQP exit flag {flag}")
