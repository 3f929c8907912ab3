"""gp_select: the constant-mean or the affine-mean GP, whichever predicts better the transitions
the clustering left out.

The models are fitted on the K training rows; the rest of the collected minute (the left-out
rows L) is data they never saw. Each candidate c is scored by its one-step error there,

.. math::

    e_c = \\frac{1}{n_x} \\sum_i \\frac{\\mathrm{RMSE}_i}{σ_i}, \\qquad
    \\mathrm{RMSE}_i = \\sqrt{\\tfrac{1}{|L|} \\textstyle\\sum_{k∈L} (f_c(x_k, u_k)_i − x^+_{k,i})^2},

σ_i the std of Δx_i over L (angles wrapped; :func:`pipeline.prediction.horizon_errors` at H = 1,
states with σ_i = 0 left out of the mean, a state whose predictions overflow making e_c
non-finite), and the lower e_c is chosen; a tie keeps the first
candidate. With fewer than ``min_left_out`` left-out rows (a dataset the clustering kept whole, or
independent samples all used for the fit) there is nothing to score on and ``fallback`` is chosen.

One step, not an H-step rollout: measured outside the DAG (seeds 0-9, the segway goal curve at K =
6-20 and the twin's push seeds), the one-step error on the left-out rows picked the closed-loop
winner in both regimes, the 20-step rollout error (and the mean over H = 1, 5, 10, 20) picked the
affine-mean GP on the twin, where it loses the push margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.prediction import horizon_errors

CRITERION = "mean over states of the one-step RMS error / std of the one-step change, on the left-out transitions"


@dataclass(frozen=True)
class Selection:
    """The chosen candidate, every candidate's score (None: not scored) and why."""

    chosen: str
    scores: dict[str, float | None]
    n_left_out: int
    reason: str  # "lowest left-out one-step error" | "fallback: ..."

    def to_dict(self) -> dict:
        return {"chosen": self.chosen, "scores": dict(self.scores), "n_left_out": self.n_left_out,
                "reason": self.reason, "criterion": CRITERION}


def left_out_rows(n_collected: int, training_rows: np.ndarray) -> np.ndarray:
    """The collected rows (ascending) that are not training rows (``source_row`` of the training set)."""
    keep = np.ones(n_collected, dtype=bool)
    rows = np.asarray(training_rows, dtype=np.int64)
    if rows.size and (rows.min() < 0 or rows.max() >= n_collected):
        raise ValueError(f"training rows must index the {n_collected} collected transitions, got "
                         f"{rows.min()}..{rows.max()}")
    keep[rows] = False
    return np.flatnonzero(keep)


def one_step_score(dynamics, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, angle_indices=()) -> float:
    """e_c of the module docstring for a model with ``predict(x, u) -> x⁺``: NaN when no state varies,
    and not finite when any varying state's error is not (an overflowing state is never skipped)."""
    with np.errstate(over="ignore", invalid="ignore"):
        err = horizon_errors(dynamics, x, u, x_next, np.zeros(len(x), dtype=np.int64), 1, angle_indices)
        varying = err.change_std > 0
        return float(err.normalised[varying].mean()) if varying.any() else float("nan")


def select_model(candidates: dict, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, angle_indices=(), *,
                 min_left_out: int, fallback: str) -> Selection:
    """The candidate (name -> dynamics, in order) with the lowest one-step score on the left-out
    transitions x, u, x_next; ``fallback`` with fewer than ``min_left_out`` of them. A candidate whose
    score is not finite (its predictions overflow) is never chosen over a finite one."""
    if fallback not in candidates:
        raise ValueError(f"fallback '{fallback}' is not a candidate ({', '.join(candidates)})")
    n = len(x)
    if n < min_left_out:
        return Selection(fallback, {name: None for name in candidates}, n,
                         f"fallback: {n} left-out transitions, fewer than {min_left_out}")
    scores = {name: one_step_score(dyn, x, u, x_next, angle_indices) for name, dyn in candidates.items()}
    finite = {name: s for name, s in scores.items() if np.isfinite(s)}
    if not finite:
        return Selection(fallback, scores, n, "fallback: no candidate's left-out error is finite")
    chosen = min(finite, key=finite.__getitem__)  # first of the lowest (dicts keep order)
    return Selection(chosen, scores, n, "lowest left-out one-step error")
