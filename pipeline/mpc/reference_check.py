"""A QP form checked against the Clarabel reference at every solve, on the data it was given.

Wraps any form of :data:`pipeline.mpc.controller.QP_FORMS` (same ``solve`` signature), so a
controller that reuses one solver instance step after step (warm starts, in-place updates) is
checked on exactly the QPs production solves: per step, d_t = max_i |u*_0,i − u^ref_0,i|, the
difference in the applied first input.
"""

from __future__ import annotations

import numpy as np

from pipeline.mpc.clarabel_reference import SOLVED as REFERENCE_SOLVED, solve_ltv_qp_clarabel
from pipeline.mpc.condensed import FALLBACK


class ReferenceCheckedQP:
    """``inner`` with every solve repeated by :func:`solve_ltv_qp_clarabel`; ``first_input_diff``
    holds d_t per solve (inf where exactly one of the two found a solution, NaN where neither did)."""

    def __init__(self, inner):
        self.inner = inner
        self.nx, self.nu, self.N = inner.nx, inner.nu, inner.N
        self.first_input_diff: list[float] = []
        self.statuses: list[tuple[str, str]] = []

    @classmethod
    def of(cls, form):
        """A ``qp_class`` for :class:`pipeline.mpc.controller.LTVMPC`: ``form`` wrapped."""
        return lambda *args, **kwargs: cls(form(*args, **kwargs))

    def solve(self, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=None):
        sol = self.inner.solve(x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi, warm=warm)
        soft_weight = getattr(self.inner, "soft_weight", None)  # (a form of one's own may have none)
        _, u_ref, _, status = solve_ltv_qp_clarabel(x0, A, B, C, x_ref, self.inner.Q, self.inner.R, self.inner.Q_f,
                                                    x_lo, x_hi, u_lo, u_hi, soft_weight=soft_weight)
        solved = sol.status in ("solved", "solved inaccurate", FALLBACK)
        ref_solved = status in REFERENCE_SOLVED
        if solved and ref_solved:
            diff = float(np.max(np.abs(sol.u[0] - u_ref[0])))
        else:
            diff = float("nan") if solved == ref_solved else float("inf")
        self.first_input_diff.append(diff)
        self.statuses.append((sol.status, status))
        return sol

    def max_first_input_diff(self) -> float:
        """The largest d_t over the solves (inf if any status disagreed)."""
        d = np.asarray(self.first_input_diff, dtype=np.float64)
        return float("nan") if np.isnan(d).all() else float(np.nanmax(d))
