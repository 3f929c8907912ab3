"""gp_select: the constant-mean or the affine-mean GP, whichever predicts better the transitions
the clustering left out.

The models are fitted on the K training rows; the rest of the collected minute (the left-out
rows L) is data they never saw. Each candidate c is scored by its one-step error there,

.. math::

    e_c = \\frac{1}{n_x} \\sum_i \\frac{\\mathrm{RMSE}_i}{σ_i}, \\qquad
    \\mathrm{RMSE}_i = \\sqrt{\\tfrac{1}{|L|} \\textstyle\\sum_{k∈L} (f_c(x_k, u_k)_i − x^+_{k,i})^2},

σ_i the std of Δx_i over L (angles wrapped; :func:`pipeline.prediction.horizon_errors` at H = 1,
states with σ_i = 0 left out of the mean, a state whose predictions overflow making e_c
non-finite), and the lower e_c is chosen; a tie keeps the first candidate.

With fewer than ``min_left_out`` left-out rows (a dataset the clustering kept whole, or independent
samples all used for the fit) the candidates are scored on their own M training rows instead, by
the closed-form leave-one-out error of each GP output o (R&W §5.4.2, eq. 5.12):

.. math::

    y_{o,i} − μ_{o,−i} = σ_o \\frac{[K_o^{-1} r_o]_i}{[K_o^{-1}]_{ii}}, \\qquad
    e_c = \\frac{1}{n_o} \\sum_o \\frac{\\mathrm{RMS}_i (y_{o,i} − μ_{o,−i})}{\\mathrm{std}_i\\, y_{o,i}},

K_o the noisy kernel matrix, r_o the standardised residuals of the prior mean (the GP posterior's
α = K⁻¹ r): the prediction of row i by the GP conditioned on the other M − 1, with the
hyperparameters and the affine mean's weights held at their fit (which saw row i). Without the
GP posteriors, or without a finite score, ``fallback`` is chosen.

One step, not an H-step rollout: measured outside the DAG (seeds 0-9, the segway goal curve at K =
6-20 and the twin's push seeds), the one-step error on the left-out rows picked the closed-loop
winner in both regimes, the 20-step rollout error (and the mean over H = 1, 5, 10, 20) picked the
affine-mean GP on the twin, where it loses the push margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.prediction import horizon_errors

CRITERION = "mean over states of the one-step RMS error / std of the one-step change, on the left-out transitions"
LOO_CRITERION = ("mean over GP outputs of the leave-one-out RMS error / std of the training targets, on the "
                 "training rows (closed form, hyperparameters and prior mean held at their fit)")
LEFT_OUT = "lowest left-out one-step error"
LEAVE_ONE_OUT = "lowest leave-one-out error on the training rows"


@dataclass(frozen=True)
class Selection:
    """The chosen candidate, every candidate's score (None: not scored) and why."""

    chosen: str
    scores: dict[str, float | None]
    n_left_out: int
    reason: str  # LEFT_OUT | LEAVE_ONE_OUT | "fallback: ..."
    criterion: str = CRITERION  # what ``scores`` measure (LOO_CRITERION for LEAVE_ONE_OUT)

    def to_dict(self) -> dict:
        return {"chosen": self.chosen, "scores": dict(self.scores), "n_left_out": self.n_left_out,
                "reason": self.reason, "criterion": self.criterion}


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


def loo_residuals(posterior) -> np.ndarray:
    """y_{o,i} − μ_{o,−i} (n_out, M), raw units: σ_o [K_o⁻¹ r_o]_i / [K_o⁻¹]_ii (module docstring),
    from a :class:`pipeline.gp.posterior.GPPosterior`'s Cholesky factor and α."""
    with torch.no_grad():
        precision_diag = torch.diagonal(torch.cholesky_inverse(posterior.cholesky), dim1=-2, dim2=-1)
        return (posterior.alpha / precision_diag * posterior.y_std[:, None]).numpy()


def loo_score(posterior, targets: np.ndarray) -> float:
    """e_c of the leave-one-out criterion for a GP posterior and its training targets (M, n_out):
    NaN when no output varies, not finite when any varying output's residual is not."""
    with np.errstate(over="ignore", invalid="ignore"):
        rms = np.sqrt(np.mean(loo_residuals(posterior) ** 2, axis=1))
        spread = np.asarray(targets, dtype=np.float64).std(axis=0)
        varying = spread > 0
        return float((rms[varying] / spread[varying]).mean()) if varying.any() else float("nan")


def _lowest(scores: dict) -> str | None:
    """The first candidate with the lowest finite score (dicts keep order); None if none is finite."""
    finite = {name: s for name, s in scores.items() if s is not None and np.isfinite(s)}
    return min(finite, key=finite.__getitem__) if finite else None


def select_model(candidates: dict, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, angle_indices=(), *,
                 min_left_out: int, fallback: str, training: dict | None = None) -> Selection:
    """The candidate (name -> dynamics, in order) with the lowest one-step score on the left-out
    transitions x, u, x_next. With fewer than ``min_left_out`` of them: the lowest leave-one-out
    score on the training rows, ``training`` mapping each name to (GP posterior, targets (M,
    n_out)); ``fallback`` without ``training``. A candidate whose score is not finite (its
    predictions overflow) is never chosen over a finite one; ``fallback`` if none is finite."""
    if fallback not in candidates:
        raise ValueError(f"fallback '{fallback}' is not a candidate ({', '.join(candidates)})")
    n = len(x)
    if n < min_left_out:
        too_few = f"{n} left-out transitions, fewer than {min_left_out}"
        if training is None:
            return Selection(fallback, {name: None for name in candidates}, n, f"fallback: {too_few}")
        scores = {name: loo_score(*training[name]) for name in candidates}
        chosen = _lowest(scores)
        if chosen is None:
            return Selection(fallback, scores, n, f"fallback: {too_few}, and no leave-one-out error is finite",
                             LOO_CRITERION)
        return Selection(chosen, scores, n, LEAVE_ONE_OUT, LOO_CRITERION)
    scores = {name: one_step_score(dyn, x, u, x_next, angle_indices) for name, dyn in candidates.items()}
    chosen = _lowest(scores)
    if chosen is None:
        return Selection(fallback, scores, n, "fallback: no candidate's left-out error is finite")
    return Selection(chosen, scores, n, LEFT_OUT)
