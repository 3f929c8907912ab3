"""The LTV-MPC QP with the states eliminated (condensed), solved by DAQP's dual active set.

With x_{k+1} = A_k x_k + B_k u_k + C_k from x_0 = x̂, the states are affine in U = [u_0; …]:
X = s + Γ U, where s_k is the free response (s_0 = x̂, s_{k+1} = A_k s_k + C_k) and Γ is block
lower-triangular (Γ_{k+1, j} = A_k Γ_{k, j} for j < k, Γ_{k+1, k} = B_k). The cost of
:mod:`pipeline.mpc.qp` is a least-squares norm,

    J(U) = ½ ‖Y [U; 1]‖²,   Y = [√(2Q̄) Γ, √(2Q̄)(s − r̄); I_N ⊗ √(2R), 0]   (√R ᵀ√R = R),

i.e. ½ Uᵀ P U + qᵀ U + const with P = 2 (Γᵀ Q̄ Γ + R̄), under u_lo ≤ U ≤ u_hi and, for the state
coordinates k ≥ 1 with a finite bound, x_lo ≤ s + Γ U ≤ x_hi.

The factor, not the Hessian. Γ stacks products of the A_k, so over a long horizon of an unstable
system P is ill-conditioned (cond(P) ~ 9e11 on an underactuated swing-up near the upright at N = 40),
and
forming P = 2ΓᵀQ̄Γ + … squares the conditioning of Y: DAQP, factoring that P, returned "solved" with
a first input off by up to 5 N of ±10 there (measured on a system's swing-up replay test). Instead Y
is reduced by
Householder QR (backward stable in Y, no squaring): Y = Q [R_uu r_u; 0 ρ], so

    J = ½ ‖R_uu U + r_u‖² + ½ ρ²,   and with w = R_uu U + r_u, i.e. U = R_uu⁻¹ (w − r_u):

    min ½ ‖w‖²   s.t.   lo − t ≤ G w ≤ hi − t,   G = [R_uu⁻¹; Γ_F R_uu⁻¹],   t = [t_u; s_F + Γ_F t_u],

with t_u = −R_uu⁻¹ r_u and Γ_F, s_F the rows of Γ, s with a finite state bound: a least-distance
problem (DAQP's own internal form, Hessian I, here handed the factor).
At N = 40 the first input then agrees with the Clarabel reference to 8e-7 on every step of that
swing-up (3e-9 at N = 20, as before), for 1.16× the old solve time at N = 20 (1.13× at 40).

Soft state bounds (``soft_weight`` μ): each bounded state row gets a slack e, lo ≤ x − e ≤ hi, and
μ Σ e² joins the cost. With v = √(2μ) e the problem stays a least-distance one, in [w; v]:

    min ½ ‖w‖² + ½ ‖v‖²   s.t.   [R_uu⁻¹ 0; Γ_F R_uu⁻¹ −I/√(2μ)] [w; v] within lo − t, hi − t,

so it is always feasible when the input box is (a push far past a bound is paid for, not refused).

Every answer is checked against the LDP's KKT conditions (:meth:`CondensedLTVQP.kkt_residual`:
stationarity w + Gᵀλ = 0, feasibility, λ_i ≠ 0 only on a bound that holds with equality, relative
to the data's scale; O(mn) on arrays already built, see KKT_TOL). An answer
that fails it is replaced by the Clarabel reference's solve of the sparse form, with the status
:data:`FALLBACK` (usable: :data:`pipeline.mpc.controller.SOLVED`), so the closed loop's records show it.

Why DAQP and not OSQP: ADMM stops at its tolerances far from the optimum of these ill-conditioned
QPs (OSQP on this QP was off by up to 5.9 of ±6 in the first input on the segway at N = 40, 0.02 at
N = 20, with the strided-``q`` bug fixed). A dual active-set method solves the KKT system of the
active set exactly (tests/test_qp_replay.py), and warm-started from the previous step's active set
(DAQP keeps it in its workspace) it needs a handful of iterations.
"""

from __future__ import annotations

import daqp
import numpy as np
from scipy.linalg import lapack

from pipeline.mpc.clarabel_reference import SOLVED as REFERENCE_SOLVED, solve_ltv_qp_clarabel
from pipeline.mpc.qp import QPDataRejected, QPSettings, QPSolution, check_qp_data, contiguous, rejected_solution

DAQP_OPTIMAL = (1, 2)  # DAQP exit flags with a solution: optimal, optimal with soft constraints
FALLBACK = "solved by the reference (DAQP failed its KKT check)"  # a usable status, never a silent one
# The largest kkt_residual of DAQP's answers on the swing-up replays of the systems' tests (N = 20 … 60)
# and tests/test_qp_replay.py: 3e-13 without state bounds, 1.9e-8 with the pendulum's (a bound left
# within DAQP's absolute feasibility tolerance, 1e-6, which this bound admits).
KKT_TOL = 1e-6


class CondensedLTVQP:
    """Drop-in for :class:`pipeline.mpc.qp.LTVQP` (same ``solve`` signature and result).

    ``settings.max_iter`` caps DAQP's active-set iterations; the OSQP tolerances do not apply.
    """

    def __init__(self, nx: int, nu: int, horizon: int, Q: np.ndarray, R: np.ndarray, Q_f: np.ndarray,
                 settings: QPSettings = QPSettings(), soft_weight: float | None = None):
        self.nx, self.nu, self.N = nx, nu, horizon
        self.settings = settings
        if soft_weight is not None and not soft_weight > 0:
            raise ValueError(f"soft_weight must be positive (or None: hard state bounds), got {soft_weight}")
        self.soft_weight = soft_weight
        self.Q, self.R, self.Q_f = (np.asarray(m, dtype=np.float64) for m in (Q, R, Q_f))
        if not (np.allclose(self.Q, np.diag(np.diag(self.Q))) and np.allclose(self.Q_f, np.diag(np.diag(self.Q_f)))):
            raise ValueError("CondensedLTVQP needs diagonal state weights")
        self.q_bar = np.concatenate([np.diag(self.Q)] * horizon + [np.diag(self.Q_f)])  # ((N+1)·nx,)
        self._sqrt_two_q = np.sqrt(2 * self.q_bar)[:, None]
        self._sqrt_two_q_k = self._sqrt_two_q.reshape(horizon + 1, nx)
        n_x, n_u = (horizon + 1) * nx, horizon * nu
        self._Y = np.zeros((n_x + n_u, n_u + 1), order="F")  # Y of the module docstring (LAPACK's order)
        e, V = np.linalg.eigh(self.R)  # √R = diag(√e) Vᵀ: a square root of a semi-definite R too
        self._Y[n_x:, :-1] = np.kron(np.eye(horizon), np.sqrt(2.0 * np.clip(e, 0.0, None))[:, None] * V.T)
        self._upper = np.triu(np.ones((n_u, n_u)))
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
        """(G, lo, hi, R_uu⁻¹, t_u, ρ, Γ, s, finite rows) of the LDP of the module docstring: lo, hi
        stack the input boxes and the finite state rows' bounds, minus t."""
        nx, nu, N = self.nx, self.nu, self.N
        # [Γ_k | s_k] in one recursion: [Γ | s]_{k+1} = A_k [Γ | s]_k + [B_k in block k | C_k].
        forcing, aug = self._forcing, self._aug  # their zero blocks stay zero
        forcing[self._b_block] = B
        forcing[:, :, -1] = C
        aug[0, :, -1] = x0
        with np.errstate(over="ignore", invalid="ignore"):  # checked below: an overflow is refused data
            for k in range(N):
                np.matmul(A[k], aug[k], out=aug[k + 1])
                aug[k + 1] += forcing[k]
        if not np.isfinite(aug).all():
            raise QPDataRejected("the states' responses over the horizon overflow (the products of the A_k: an "
                                 "unstable linearisation along a plan far past anything physical)")
        n_x = (N + 1) * nx
        flat = aug.reshape(n_x, N * nu + 1)
        G_all, s_flat = flat[:, :-1], flat[:, -1]
        Y = self._Y
        np.multiply(G_all, self._sqrt_two_q, out=Y[:n_x, :-1])  # √(2Q̄) [Γ | s − r̄]
        Y[:n_x, -1] = ((aug[:, :, -1] - x_ref) * self._sqrt_two_q_k).reshape(-1)
        # Householder QR (LAPACK dgeqrf, no Q formed): [R_uu r_u; 0 ρ] in the upper triangle of
        # factor's first N·nu + 1 rows, Yᵀ Y = [R_uu r_u; 0 ρ]ᵀ [R_uu r_u; 0 ρ]
        factor = lapack.dgeqrf(Y)[0]
        n_u = N * nu
        R_inv, info = lapack.dtrtri(factor[:n_u, :n_u])  # reads the upper triangle only
        if info != 0:  # R̄ ≻ 0 keeps R_uu invertible: reached only by non-finite data
            raise QPDataRejected(f"the condensed cost's factor is singular (LAPACK dtrtri info {info})")
        R_inv *= self._upper  # the strict lower triangle holds dgeqrf's reflectors
        t_u = -(R_inv @ factor[:n_u, n_u])
        finite = self._finite_rows(x_lo, x_hi)
        if finite.size:
            G_F = G_all[finite]
            G, t = np.vstack([R_inv, G_F @ R_inv]), np.concatenate([t_u, s_flat[finite] + G_F @ t_u])
            if self.soft_weight is not None:  # the slacks' columns [0; −I/√(2μ)]
                slack = np.zeros((G.shape[0], finite.size))
                slack[n_u:] = -np.eye(finite.size) / np.sqrt(2.0 * self.soft_weight)
                G = np.hstack([G, slack])
        else:
            G, t = np.ascontiguousarray(R_inv), t_u
        lo = np.concatenate([u_lo.reshape(-1), x_lo.reshape(-1)[finite]]) - t
        hi = np.concatenate([u_hi.reshape(-1), x_hi.reshape(-1)[finite]]) - t
        return G, lo, hi, R_inv, t_u, float(factor[n_u, n_u]), G_all, s_flat, finite

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None) -> QPSolution:
        """As :meth:`pipeline.mpc.qp.LTVQP.solve`; ``warm`` is not used (DAQP keeps its active set)."""
        nx, nu, N = self.nx, self.nu, self.N
        try:
            G, lo, hi, R_inv, t_u, rho, G_all, s_flat, finite = self.condense(x0, A, B, C, x_ref, x_lo, x_hi, u_lo,
                                                                              u_hi)
            w, lam, status, iterations = self._solve_ldp(G, lo, hi, finite)
        except QPDataRejected as exc:
            self._rows = None  # set up afresh on the next good data
            return rejected_solution(exc, N, nx, nu)
        if w is not None and self.kkt_residual(G, lo, hi, w, lam) > KKT_TOL:
            self._rows = None  # DAQP's active set is suspect: set up afresh on the next solve
            return self._fallback(x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, iterations)
        slack_cost = 0.0
        if w is None:
            w = np.full(N * nu, np.nan)
        elif w.size > N * nu:  # soft bounds: [w; v], ½‖v‖² the slacks' penalty μ Σ e²
            w, v = w[:N * nu], w[N * nu:]
            slack_cost = 0.5 * float(v @ v)
        # Clipped: an active input bound comes back as bound ± 1e-13 through R_uu⁻¹ (the KKT check
        # has bounded the violation); the plant gets the bound itself, as from DAQP's simple bounds.
        U = np.clip(R_inv @ w + t_u, u_lo.reshape(-1), u_hi.reshape(-1))
        X = (s_flat + G_all @ U).reshape(N + 1, nx)
        objective = 0.5 * float(w @ w) + 0.5 * rho * rho + slack_cost
        return QPSolution(x=X, u=U.reshape(N, nu), status=status, iterations=iterations, objective=objective)

    @staticmethod
    def kkt_residual(G, lo, hi, w, lam) -> float:
        """The largest KKT violation of (w, λ) for min ½‖w‖² s.t. lo ≤ Gw ≤ hi, with DAQP's signs
        (λ_i > 0 on an upper bound, < 0 on a lower one; the sign is the dual feasibility):

        stationarity ‖w + Gᵀλ‖∞ / (1 + ‖w‖∞), and ‖Gw − b‖∞ / (1 + ‖Gw‖∞) with b_i = hi_i where
        λ_i > 0, lo_i where λ_i < 0 (complementarity: those bounds hold with equality) and Gw_i
        clipped to [lo_i, hi_i] elsewhere (primal feasibility). Two mat-vecs and O(m) more."""
        Gw = G @ w
        stationarity = float(np.abs(w + G.T @ lam).max()) / (1.0 + float(np.abs(w).max()))
        b = np.where(lam > 0, hi, np.where(lam < 0, lo, np.clip(Gw, lo, hi)))
        return max(stationarity, float(np.abs(Gw - b).max()) / (1.0 + float(np.abs(Gw).max())))

    def _fallback(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, iterations) -> QPSolution:
        """The Clarabel reference's solve of the sparse form (pipeline.mpc.clarabel_reference), with
        the status :data:`FALLBACK`; a NaN plan with a failed status if the reference has none."""
        X, U, objective, status = solve_ltv_qp_clarabel(x0, A, B, C, x_ref, self.Q, self.R, self.Q_f, x_lo, x_hi,
                                                        u_lo, u_hi, soft_weight=self.soft_weight)
        if status not in REFERENCE_SOLVED:
            return QPSolution(x=np.full_like(X, np.nan), u=np.full_like(U, np.nan),
                              status=f"DAQP failed its KKT check, the reference: {status}", iterations=iterations,
                              objective=float("nan"))
        return QPSolution(x=X, u=U, status=FALLBACK, iterations=iterations, objective=objective)

    def _solve_ldp(self, G, lo, hi, finite):
        """min ½wᵀw s.t. lo ≤ G w ≤ hi by DAQP; returns (w or None, λ or None, status, iterations)."""
        m = self.N * self.nu + len(finite)
        # Contiguous (condense builds them afresh at every solve, so DAQP may keep these buffers).
        G = np.ascontiguousarray(G, dtype=np.float64)
        lo, hi = contiguous("l", lo, m), contiguous("u", hi, m)
        n = G.shape[1]  # N·nu, plus a slack per bounded state row when they are soft
        check_qp_data(np.zeros(n), lo, hi, ("G", G))
        if self._model is None or self._rows is None or not np.array_equal(finite, self._rows):
            self._model = daqp.Model()
            flag, _ = self._model.setup(np.eye(n), np.zeros(n), G, hi, lo)
            if flag < 0:
                return None, None, f"DAQP setup failed ({_daqp_status(flag)})", 0
            self._model.settings = {"iter_limit": int(self.settings.max_iter)}
            self._rows = finite
        else:
            self._model.update(A=G, bupper=hi, blower=lo)
        w, _, flag, info = self._model.solve()
        if flag not in DAQP_OPTIMAL:
            return None, None, _daqp_status(flag), int(info["iterations"])
        return (np.asarray(w, dtype=np.float64), np.asarray(info["lam"], dtype=np.float64), "solved",
                int(info["iterations"]))


def _daqp_status(flag: int) -> str:
    """DAQP's exit flag as a status string (https://darnstrom.github.io/daqp/parameters)."""
    return {-1: "primal infeasible", -2: "cycling detected", -3: "unbounded", -4: "maximum iterations reached",
            -5: "non-convex", -6: "initial active set overdetermined"}.get(flag, f"DAQP exit flag {flag}")
