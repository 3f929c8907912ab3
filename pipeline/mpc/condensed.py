"""The LTV-MPC QP with the states eliminated (condensed): a dense QP in the inputs only.

With x_{k+1} = A_k x_k + B_k u_k + C_k from x_0 = x̂, the states are affine in U = [u_0; …]:
X = s + Γ U, where s_k is the free response (s_0 = x̂, s_{k+1} = A_k s_k + C_k) and Γ is block
lower-triangular (Γ_{k+1, j} = A_k Γ_{k, j} for j < k, Γ_{k+1, k} = B_k). The cost of
:mod:`pipeline.mpc.qp` becomes

    ½ Uᵀ P U + qᵀ U,   P = 2 (Γᵀ Q̄ Γ + R̄),   q = 2 Γᵀ Q̄ (s − r̄),

under u_lo ≤ U ≤ u_hi and, for the state coordinates with a finite bound, x_lo − s ≤ Γ U ≤ x_hi − s.
OSQP then factors a KKT system of size N·nu (+ bound rows) instead of (N+1)·nx + N·nu:
the same optimum, found faster when nx ≫ nu.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from pipeline.mpc.qp import QPSettings, QPSolution, osqp_settings


class CondensedLTVQP:
    """Drop-in for :class:`pipeline.mpc.qp.LTVQP` (same ``solve`` signature and result)."""

    def __init__(self, nx: int, nu: int, horizon: int, Q: np.ndarray, R: np.ndarray, Q_f: np.ndarray,
                 settings: QPSettings = QPSettings()):
        self.nx, self.nu, self.N = nx, nu, horizon
        self.settings = settings
        q_diag = [np.diag(Q)] * horizon + [np.diag(Q_f)]
        if not (np.allclose(Q, np.diag(np.diag(Q))) and np.allclose(Q_f, np.diag(np.diag(Q_f)))):
            raise ValueError("CondensedLTVQP needs diagonal state weights")
        self.q_bar = np.concatenate(q_diag)  # ((N+1)·nx,)
        self.R_bar = np.kron(np.eye(horizon), np.asarray(R, dtype=np.float64))
        self._two_q_bar, self._two_R_bar = 2 * self.q_bar[:, None], 2 * self.R_bar
        self._bounds_seen: tuple | None = None
        self.Q, self.Q_f = np.asarray(Q, dtype=np.float64), np.asarray(Q_f, dtype=np.float64)
        self._solver = None
        self._rows: np.ndarray | None = None  # state coordinates with a finite bound (flat index)
        k = np.arange(horizon)
        # (k, row i, column k·nu + j) of B_k in the forcing [B_k in block k | C_k]
        self._b_block = (k[:, None, None], np.arange(nx)[None, :, None], (k[:, None] * nu + np.arange(nu))[:, None, :])
        self._forcing = np.zeros((horizon, nx, horizon * nu + 1))
        self._aug = np.zeros((horizon + 1, nx, horizon * nu + 1))  # [Γ_k | s_k], row block 0 = [0 | x̂]

    def _setup(self, P: np.ndarray, q: np.ndarray, G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        n = self.N * self.nu
        P_csc = sp.csc_matrix(np.triu(np.ones((n, n))))  # dense upper triangle: a fixed pattern
        A_csc = sp.csc_matrix(np.vstack([np.eye(n), np.ones_like(G)]))
        self._P_entries, self._A_entries = _csc_entries(P_csc), _csc_entries(A_csc)
        self._P_flat = np.ravel_multi_index(self._P_entries, P.shape)  # the same entries of P.ravel()
        P_csc.data = P[self._P_entries]
        A_csc.data = self._constraint_matrix(G)[self._A_entries]
        self._solver = osqp.OSQP()
        self._solver.setup(P=P_csc, q=q, A=A_csc, l=lo, u=hi, **osqp_settings(self.settings))

    def _finite_rows(self, x_lo: np.ndarray, x_hi: np.ndarray) -> np.ndarray:
        """Flat indices k·nx + i (k ≥ 1) of the states with a finite bound; recomputed only when
        other bound arrays come in (the controller passes the same ones while no trust region is set)."""
        if self._bounds_seen is None or self._bounds_seen[0] is not x_lo or self._bounds_seen[1] is not x_hi:
            finite = np.flatnonzero(np.isfinite(x_lo.reshape(-1)) | np.isfinite(x_hi.reshape(-1)))
            self._bounds_seen = (x_lo, x_hi, finite[finite >= self.nx])  # x_0 is fixed
        return self._bounds_seen[2]

    def _constraint_matrix(self, G: np.ndarray) -> np.ndarray:
        """[I; G]: the input boxes, then the rows of the finitely bounded states."""
        return np.vstack([np.eye(self.N * self.nu), G])

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None) -> QPSolution:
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
        q = gram[:-1, -1]
        constant = 0.5 * float(gram[-1, -1])
        finite = self._finite_rows(x_lo, x_hi)
        if len(finite):
            flat_lo, flat_hi = x_lo.reshape(-1), x_hi.reshape(-1)
            lo = np.concatenate([u_lo.reshape(-1), flat_lo[finite] - s_flat[finite]])
            hi = np.concatenate([u_hi.reshape(-1), flat_hi[finite] - s_flat[finite]])
        else:
            lo, hi = u_lo.reshape(-1), u_hi.reshape(-1)
        G_rows = G[finite]
        if self._solver is None or self._rows is None or not np.array_equal(finite, self._rows):
            self._rows = finite
            self._setup(P, q, G_rows, lo, hi)
        elif len(finite):
            self._solver.update(q=q, l=lo, u=hi, Px=P.ravel().take(self._P_flat),
                                Ax=self._constraint_matrix(G_rows)[self._A_entries])
        else:  # input boxes only: the constraint matrix is I, fixed
            self._solver.update(q=q, l=lo, u=hi, Px=P.ravel().take(self._P_flat))
        if warm is not None:
            self._solver.warm_start(x=warm[1].reshape(-1))
        result = self._solver.solve(raise_error=False)
        U = result.x if result.x is not None else np.full(N * nu, np.nan)
        X = (s_flat + G @ U).reshape(N + 1, nx)
        objective = float(result.info.obj_val) + constant
        return QPSolution(x=X, u=U.reshape(N, nu), status=str(result.info.status),
                          iterations=int(result.info.iter), objective=objective)


def _csc_entries(pattern: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) of every stored entry of ``pattern``, in its data order."""
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return pattern.indices.copy(), cols
