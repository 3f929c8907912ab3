"""torch's L-BFGS (``torch.optim.LBFGS`` with ``line_search_fn="strong_wolfe"``) on numpy vectors.

The per-output fits minimise a function of nine numbers a few hundred times per fit; torch's
optimiser spends most of that time in its own per-operation overhead (its two-loop recursion is
about a hundred tensor calls per iteration on 9-vectors). This is the same algorithm, step for
step, on numpy arrays and Python floats, so that the closed-form fit
(:mod:`pipeline.gp.fit_closed_form`) follows the GPyTorch reference's path up to rounding:

- direction: d = −g on the first iteration, then the two-loop recursion over the last
  ``history_size`` pairs (s, y) with y ᵀs > 1e-10, scaled by H₀ = sᵀy / yᵀy of the newest pair;
- step: t = min(1, 1/‖g‖₁)·lr on the first iteration, lr after; the strong-Wolfe line search
  (c₁ = 1e-4, c₂ = 0.9; bracketing by cubic interpolation within [t + 0.01(t − t_prev), 10 t], then
  zoom with the 10 % safeguard; at most ``max_eval`` evaluations in all);
- stops: max |g| ≤ ``tolerance_grad``, gᵀd > −``tolerance_change``, a step or loss change below
  ``tolerance_change``, ``max_iter`` iterations or ``max_eval`` = 1.25 ``max_iter`` evaluations.

An exception raised by ``f`` (a loss that is not finite, in the fits) ends the run, as in torch.
``f`` must return a fresh gradient array each call (torch copies every gradient it keeps).
As in torch, a line search may take one evaluation past ``max_eval``.
``tests/test_gp_lbfgs.py`` checks the path against torch's on the same functions.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

Objective = Callable[[np.ndarray], tuple[float, np.ndarray]]  # x -> (f(x), ∇f(x))
C1, C2, LINE_SEARCH_TOLERANCE = 1e-4, 0.9, 1e-9  # torch's _strong_wolfe defaults


def _ratio(a: float, b: float) -> float:
    """a / b with IEEE semantics (±inf, NaN for 0/0), as torch's 0-d tensors divide: the line
    search reaches b = 0 on a straight stretch (equal slopes), and torch then clips ±inf."""
    if b != 0.0:
        return a / b
    if a == 0.0 or math.isnan(a):
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def cubic_minimiser(x1, f1, g1, x2, f2, g2, bounds=None) -> float:
    """The minimiser of the cubic through (x1, f1, g1) and (x2, f2, g2), clipped to ``bounds``
    (default: between x1 and x2); their midpoint where the cubic has no minimum (or a value is
    NaN), as torch's ``_cubic_interpolate``."""
    lo, hi = bounds if bounds is not None else ((x1, x2) if x1 <= x2 else (x2, x1))
    d1 = g1 + g2 - _ratio(3 * (f1 - f2), x1 - x2)  # torch's order of operations: 3 (f1 − f2) first
    d2_square = d1 * d1 - g1 * g2
    if not d2_square >= 0:
        return (lo + hi) / 2.0
    d2 = math.sqrt(d2_square)
    if x1 <= x2:
        at = x2 - (x2 - x1) * _ratio(g2 + d2 - d1, g2 - g1 + 2 * d2)
    else:
        at = x1 - (x1 - x2) * _ratio(g1 + d2 - d1, g1 - g2 + 2 * d2)
    return min(max(at, lo), hi)  # a NaN position stays NaN, as torch's min(max(·)) of a NaN tensor


def strong_wolfe(f: Objective, x: np.ndarray, t: float, d: np.ndarray, loss: float, grad: np.ndarray, gtd: float,
                 max_ls: int):
    """A step t along d satisfying the strong Wolfe conditions (or the best bracketed one):
    (f, ∇f, t, evaluations) there."""
    d_norm = float(np.abs(d).max())
    f_new, g_new = f(x + t * d)
    evals = 1
    gtd_new = float(g_new @ d)
    t_prev, f_prev, g_prev, gtd_prev = 0.0, loss, grad, gtd
    done, ls_iter = False, 0
    bracket = bracket_f = bracket_g = bracket_gtd = None
    while ls_iter < max_ls:  # bracketing
        if f_new > loss + C1 * t * gtd or (ls_iter > 1 and f_new >= f_prev):
            bracket, bracket_f, bracket_g, bracket_gtd = [t_prev, t], [f_prev, f_new], [g_prev, g_new], [gtd_prev,
                                                                                                          gtd_new]
            break
        if abs(gtd_new) <= -C2 * gtd:
            bracket, bracket_f, bracket_g, done = [t], [f_new], [g_new], True
            break
        if gtd_new >= 0:
            bracket, bracket_f, bracket_g, bracket_gtd = [t_prev, t], [f_prev, f_new], [g_prev, g_new], [gtd_prev,
                                                                                                          gtd_new]
            break
        previous = t
        t = cubic_minimiser(t_prev, f_prev, gtd_prev, t, f_new, gtd_new, bounds=(t + 0.01 * (t - t_prev), t * 10))
        t_prev, f_prev, g_prev, gtd_prev = previous, f_new, g_new, gtd_new
        f_new, g_new = f(x + t * d)
        evals += 1
        gtd_new = float(g_new @ d)
        ls_iter += 1
    if ls_iter == max_ls:
        bracket, bracket_f, bracket_g = [0.0, t], [loss, f_new], [grad, g_new]
    insufficient = False
    low, high = (0, 1) if bracket_f[0] <= bracket_f[-1] else (1, 0)
    while not done and ls_iter < max_ls:  # zoom
        if abs(bracket[1] - bracket[0]) * d_norm < LINE_SEARCH_TOLERANCE:
            break
        t = cubic_minimiser(bracket[0], bracket_f[0], bracket_gtd[0], bracket[1], bracket_f[1], bracket_gtd[1])
        top, bottom = max(bracket), min(bracket)
        eps = 0.1 * (top - bottom)
        if min(top - t, t - bottom) < eps:  # too close to an end: move it in, unless progress was fine
            if insufficient or t >= top or t <= bottom:
                t = top - eps if abs(t - top) < abs(t - bottom) else bottom + eps
                insufficient = False
            else:
                insufficient = True
        else:
            insufficient = False
        f_new, g_new = f(x + t * d)
        evals += 1
        gtd_new = float(g_new @ d)
        ls_iter += 1
        if f_new > loss + C1 * t * gtd or f_new >= bracket_f[low]:
            bracket[high], bracket_f[high], bracket_g[high], bracket_gtd[high] = t, f_new, g_new, gtd_new
            low, high = (0, 1) if bracket_f[0] <= bracket_f[1] else (1, 0)
        else:
            if abs(gtd_new) <= -C2 * gtd:
                done = True
            elif gtd_new * (bracket[high] - bracket[low]) >= 0:
                bracket[high], bracket_f[high] = bracket[low], bracket_f[low]
                bracket_g[high], bracket_gtd[high] = bracket_g[low], bracket_gtd[low]
            bracket[low], bracket_f[low], bracket_g[low], bracket_gtd[low] = t, f_new, g_new, gtd_new
    return bracket_f[low], bracket_g[low], bracket[low], evals


def minimise(f: Objective, x0: np.ndarray, max_iter: int, tolerance_grad: float = 1e-7,
             tolerance_change: float = 1e-9, history_size: int = 100, lr: float = 1.0,
             max_eval: int | None = None) -> np.ndarray:
    """L-BFGS with the strong-Wolfe line search from x0 (see the module docstring): the last
    iterate. Defaults as torch's."""
    max_eval = max_eval if max_eval is not None else max_iter * 5 // 4
    x = np.array(x0, dtype=np.float64)
    loss, grad = f(x)
    evals = 1
    if np.abs(grad).max() <= tolerance_grad:
        return x
    steps, diffs, rho = [], [], []  # s, y, 1/yᵀs of the kept pairs, oldest first
    h_diag = 1.0
    d = t = prev_grad = None
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        if n_iter == 1:
            d = -grad
        else:
            y, s = grad - prev_grad, d * t
            ys = float(y @ s)
            if ys > 1e-10:
                if len(diffs) == history_size:
                    steps.pop(0); diffs.pop(0); rho.pop(0)
                diffs.append(y); steps.append(s); rho.append(1.0 / ys)
                h_diag = ys / float(y @ y)
            q = -grad
            alpha = [0.0] * len(diffs)
            for i in range(len(diffs) - 1, -1, -1):
                alpha[i] = float(steps[i] @ q) * rho[i]
                q = q - alpha[i] * diffs[i]
            d = q * h_diag
            for i in range(len(diffs)):
                beta = float(diffs[i] @ d) * rho[i]
                d = d + (alpha[i] - beta) * steps[i]
        prev_grad, prev_loss = grad, loss
        t = min(1.0, 1.0 / float(np.abs(grad).sum())) * lr if n_iter == 1 else lr
        gtd = float(grad @ d)
        if gtd > -tolerance_change:
            break
        loss, grad, t, ls_evals = strong_wolfe(f, x, t, d, loss, grad, gtd, max_ls=max_eval - evals)
        x = x + t * d
        evals += ls_evals
        if n_iter == max_iter or evals >= max_eval or np.abs(grad).max() <= tolerance_grad:
            break
        if np.abs(d * t).max() <= tolerance_change or abs(loss - prev_loss) < tolerance_change:
            break
    return x
