"""LTV-MPC by the paper's Algorithm 1: shift the last optimum, re-linearise along it, solve, apply.

At step t with measured state x̂ and the previous optimum (x*_{0:N}, u*_{0:N−1}):

1. candidate x̄_0 = x̂, x̄_k = x*_{k+1} (k = 1…N−1), ū_k = u*_{k+1} (ū_{N−1} = u*_{N−1});
2. (A_k, B_k, C_k) = model.affine(x̄_k, ū_k) for k = 0…N−1;
3. solve the QP of :mod:`pipeline.mpc.qp` with trust region |u_k − ū_k| ≤ δ_u, |x_k − x̄_k| ≤ δ_x
   (centred on ū_k, x̄_k projected onto the bounds, so the box is never empty);
4. apply u*_0.

Angle coordinates of x̂ are wrapped into [−π, π). The previous optimum is moved by the multiple
of 2π that puts its next node nearest x̂ (a measurement crossing the ±π seam, or a plant that
reports unwrapped angles, keeps its plan), and the reference r takes the goal's copy nearest the
plan's last node (a swing through the seam does not flip which upright the plan aims for); at
the first step, the copy nearest x̂.
Uncertainty-aware (``tighten_sigmas`` c > 0, with the GP's increment variance): the state bounds
of step k are tightened to x_lo + c σ_k ≤ x_k ≤ x_hi − c σ_k, σ_k the GP's uncertainty propagated
along the candidate by its linearisation closed by its LQR gains (:mod:`pipeline.uncertainty`;
zero-order robust GP-MPC: σ_k is held fixed in the QP), before the trust region; ``state_bound_weight`` makes the state
bounds soft (a quadratic penalty on their violation: a push past a bound is paid for, the QP stays
feasible).
With ``candidate = "rollout"`` the candidate states are the model's rollout of the shifted
inputs from x̂ (dynamically consistent, as in real-time-iteration SQP); a state trust
region |x_k − x̄_k| ≤ δ_x keeps the plan where its linearisation holds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.dynamics import DynamicsModel
from pipeline.mpc.condensed import FALLBACK, CondensedLTVQP
from pipeline.mpc.qp import LTVQP, QPSettings, QPSolution, nan_solution
from pipeline.uncertainty import IncrementVariance, lqr_gains, propagated_std, tightened_bounds

# condensed: the inputs alone, by DAQP's dual active set (exact; the fast path, used everywhere);
# sparse: states and inputs, by OSQP (ADMM; the reference form, can stop at its iteration limit).
QP_FORMS = {"condensed": CondensedLTVQP, "sparse": LTVQP}

# status strings with a usable solution: OSQP's two, and the condensed form's reference fallback
SOLVED = ("solved", "solved inaccurate", FALLBACK)
NONFINITE_MODEL = "non-finite model"  # the model's candidate or (A, B, C) held a NaN or inf: no QP


@dataclass(frozen=True)
class MPCSettings:
    horizon: int
    Q: list[float]
    R: list[float]
    Q_f: list[float]
    x_ref: list[float]
    u_lo: list[float]
    u_hi: list[float]
    x_lo: list[float] | None = None
    x_hi: list[float] | None = None
    trust_u: float | None = None
    trust_x: list[float] | None = None
    first_step_iterations: int = 1
    candidate: str = "rollout"  # "rollout": re-simulate the shifted inputs from x̂; "shifted": shifted plan
    qp_form: str = "condensed"  # a key of QP_FORMS
    qp: QPSettings = field(default_factory=QPSettings)
    state_bound_weight: float | None = None  # soft state bounds: cost per unit² of violation (None: hard)
    tighten_sigmas: float = 0.0  # c: state bounds tightened by c σ_k of the GP's propagated uncertainty
    tighten_feedback: bool = True  # σ_k propagated through the plan closed by its LQR gains (False: open loop)


def settings_from_config(mpc: dict, x_ref, uncertainty_aware: bool = False) -> MPCSettings:
    """MPCSettings from a plain conf/mpc/*.yaml mapping (checked by :mod:`pipeline.config`);
    ``uncertainty_aware``: the tightened variant, its state bounds, weight, σ multiple and
    feedback from ``mpc.tightened`` in place of x_lo, x_hi and state_bound_weight."""
    m = dict(mpc)
    qp, tightened = QPSettings(**m.pop("qp")), m.pop("tightened", None)
    if uncertainty_aware:
        m.update(x_lo=tightened["x_lo"], x_hi=tightened["x_hi"], state_bound_weight=tightened["bound_weight"],
                 tighten_sigmas=float(tightened["sigmas"]), tighten_feedback=bool(tightened["feedback"]))
    return MPCSettings(x_ref=list(x_ref), qp=qp, **m)


@dataclass
class StepResult:
    u: np.ndarray  # applied input (nu,)
    plan_x: np.ndarray  # (N+1, nx), in the measured state's angle branch
    plan_u: np.ndarray  # (N, nu)
    x_pred_next: np.ndarray  # plan_x[1] moved back to the measured state's branch
    status: str
    iterations: int
    linearize_s: float
    solve_s: float
    step_s: float  # the whole step: candidate, linearisation, QP
    tightening_std: np.ndarray | None = None  # (N+1, nx) σ_k the bounds were tightened by (tightening only)


class LTVMPC:
    """Algorithm 1 around any :class:`pipeline.dynamics.DynamicsModel`."""

    def __init__(self, model: DynamicsModel, settings: MPCSettings, angle_indices: list[int] = (), qp_class=None,
                 variance: IncrementVariance | None = None):
        self.model, self.s = model, settings
        if settings.tighten_sigmas < 0:
            raise ValueError(f"tighten_sigmas must be ≥ 0, got {settings.tighten_sigmas}")
        if settings.tighten_sigmas > 0 and variance is None:
            raise ValueError("tighten_sigmas > 0 needs the model's increment variance (a GP model)")
        self.variance = variance
        nx, nu, N = model.nx, model.nu, settings.horizon
        self.nx, self.nu, self.N = nx, nu, N
        self.angles = list(angle_indices)
        if qp_class is None:
            if settings.qp_form not in QP_FORMS:
                raise ValueError(f"unknown qp_form '{settings.qp_form}' ({' | '.join(QP_FORMS)})")
            qp_class = QP_FORMS[settings.qp_form]
        self._Q, self._R, self._Q_f = np.diag(settings.Q), np.diag(settings.R), np.diag(settings.Q_f)
        # soft_weight only for soft bounds: a QP form of one's own need not know the keyword
        soft = {} if settings.state_bound_weight is None else {"soft_weight": settings.state_bound_weight}
        self.qp = qp_class(nx, nu, N, self._Q, self._R, self._Q_f, settings.qp, **soft)
        self.x_ref = np.asarray(settings.x_ref, dtype=np.float64)
        inf = np.full(nx, np.inf)
        self._x_lo = np.asarray(settings.x_lo, dtype=np.float64) if settings.x_lo is not None else -inf
        self._x_hi = np.asarray(settings.x_hi, dtype=np.float64) if settings.x_hi is not None else inf
        self._u_lo = np.asarray(settings.u_lo, dtype=np.float64)
        self._u_hi = np.asarray(settings.u_hi, dtype=np.float64)
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        # The bounds over the horizon, tiled once (trust regions narrow copies of them).
        self._x_box = (np.tile(self._x_lo, (N + 1, 1)), np.tile(self._x_hi, (N + 1, 1)))
        self._u_box = (np.tile(self._u_lo, (N, 1)), np.tile(self._u_hi, (N, 1)))
        for bound in (*self._x_box, *self._u_box):  # shared with the QP step after step: never written
            bound.flags.writeable = False

    def reset(self) -> None:
        self._plan = None

    def set_reference(self, x_ref) -> None:
        """Track ``x_ref`` (nx,) from the next step on."""
        self.x_ref = np.asarray(x_ref, dtype=np.float64)

    def clip_input(self, u: np.ndarray) -> np.ndarray:
        """``u`` clipped to the input bounds."""
        return np.clip(u, self._u_lo, self._u_hi)

    def _branch_offset(self, x: np.ndarray) -> np.ndarray:
        offset = np.zeros(self.nx)
        for i in self.angles:
            offset[i] = ((x[i] + math.pi) % (2 * math.pi) - math.pi) - x[i]
        return offset

    def _rollout(self, x0: np.ndarray, u_bar: np.ndarray) -> np.ndarray:
        x_bar = np.empty((self.N + 1, self.nx))
        x_bar[0] = x0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # non-finite: see _solve_once
            for k in range(self.N):
                x_bar[k + 1] = self.model.predict(x_bar[k], u_bar[k])[0]
        return x_bar

    def _candidate(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shifted previous optimum (states re-simulated from x̂ for "rollout").

        At the first step: x̂ held over the horizon with zero input. (A zero-input rollout of an
        unstable system falls through radians over a long horizon and makes a poor first
        linearisation: the N = 40 segway MPC then fell from a 0.01 rad perturbation.)
        """
        if self._plan is None:
            u_bar = np.tile(np.clip(0.0, self._u_lo, self._u_hi), (self.N, 1))
            return np.tile(x0, (self.N + 1, 1)), u_bar
        px, pu = self._plan
        u_bar = np.vstack([pu[1:], pu[-1:]])
        if self.s.candidate == "rollout":
            return self._rollout(x0, u_bar), u_bar
        return np.vstack([x0, px[2:], px[-1:]]), u_bar

    def _align_plan(self, x0: np.ndarray) -> np.ndarray:
        """Move the stored plan into x0's 2π branch (its next node nearest x0); the reference's
        angle copies nearest the plan's last node (nearest x0 without a plan)."""
        ref = self.x_ref.copy()
        end = x0 if self._plan is None else None
        if self._plan is not None:
            px = self._plan[0].copy()
            for i in self.angles:
                px[:, i] += 2 * math.pi * np.round((x0[i] - px[1, i]) / (2 * math.pi))
            self._plan = (px, self._plan[1])
            end = px[-1]
        for i in self.angles:
            ref[i] += 2 * math.pi * np.round((end[i] - ref[i]) / (2 * math.pi))
        return ref

    def _solve_once(self, x0, x_bar, u_bar, ref) -> tuple[QPSolution, float, float, np.ndarray | None]:
        t0 = time.perf_counter()
        # A plan that a failing controller extrapolated far past anything physical (an unstable
        # linearisation under saturated inputs, with no state bounds: a pushed segway's plan reached
        # 1e4 rad/s) can overflow the model there. That is an outcome of the step, checked just
        # below and recorded as the status NONFINITE_MODEL, not a numerical accident to warn about.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            A, B, C = self.model.affine(x_bar[:-1], u_bar)
        t1 = time.perf_counter()
        if not (np.isfinite(x_bar).all() and np.isfinite(A).all() and np.isfinite(B).all() and np.isfinite(C).all()):
            return nan_solution(NONFINITE_MODEL, self.N, self.nx, self.nu), t1 - t0, 0.0, None
        (x_lo, x_hi), (u_lo, u_hi) = self._x_box, self._u_box
        std = None
        if self.s.tighten_sigmas > 0:  # σ_k along the candidate, closed by its LQR gains
            A_cl = A
            if self.s.tighten_feedback:
                A_cl = A + B @ lqr_gains(A, B, self._Q, self._R, self._Q_f)
            std = propagated_std(A_cl[None], self.variance(x_bar[:-1], u_bar)[None])[0]
            x_lo, x_hi = tightened_bounds(x_lo, x_hi, self.s.tighten_sigmas * std)
        if self.s.trust_x is not None:
            dx = np.asarray(self.s.trust_x, dtype=np.float64)
            x_lo, x_hi = x_lo.copy(), x_hi.copy()
            # around the candidate projected onto the box: never an empty interval
            centre = np.clip(x_bar[1:], x_lo[1:], x_hi[1:])
            x_lo[1:] = np.maximum(x_lo[1:], centre - dx)
            x_hi[1:] = np.minimum(x_hi[1:], centre + dx)
        if self.s.trust_u is not None:
            centre = np.clip(u_bar, u_lo, u_hi)
            u_lo = np.maximum(u_lo, centre - self.s.trust_u)
            u_hi = np.minimum(u_hi, centre + self.s.trust_u)
        sol = self.qp.solve(x0, A, B, C, ref, x_lo, x_hi, u_lo, u_hi, warm=(x_bar, u_bar))
        return sol, t1 - t0, time.perf_counter() - t1, std

    def step(self, x_measured: np.ndarray) -> StepResult:
        """One control step from the measured state (nx,)."""
        t_start = time.perf_counter()
        offset = self._branch_offset(x_measured)
        x0 = np.asarray(x_measured, dtype=np.float64) + offset
        ref = self._align_plan(x0)
        x_bar, u_bar = self._candidate(x0)
        iterations = self.s.first_step_iterations if self._plan is None else 1
        lin_s = solve_s = 0.0
        for iteration in range(iterations):
            sol, lin, slv, std = self._solve_once(x0, x_bar, u_bar, ref)
            lin_s, solve_s = lin_s + lin, solve_s + slv
            if sol.status not in SOLVED or iteration == iterations - 1:
                break  # (a solved last iteration's plan is sol itself: no next candidate to build)
            u_bar = sol.u
            x_bar = self._rollout(x0, u_bar) if self.s.candidate == "rollout" else np.vstack([x0, sol.x[1:]])
        if sol.status in SOLVED:
            self._plan = (sol.x, sol.u)
            u = sol.u[0].copy()
        else:
            # No usable QP solution: fall back to the shifted plan (or hold the first candidate).
            u = np.clip(u_bar[0], self._u_lo, self._u_hi)
            self._plan = (x_bar, u_bar)
            sol = QPSolution(x=x_bar, u=u_bar, status=sol.status, iterations=sol.iterations,
                             objective=float("nan"))
        return StepResult(u=u, plan_x=sol.x.copy(), plan_u=sol.u.copy(), x_pred_next=sol.x[1] - offset,
                          status=sol.status, iterations=sol.iterations, linearize_s=lin_s, solve_s=solve_s,
                          step_s=time.perf_counter() - t_start, tightening_std=std)
