"""The GP fit's (output, restart) runs as one batched problem (``FitSettings(engine="batched")``).

Every member b = (o, r) of the batch (outputs × restarts, output-major) has the objective of
:func:`pipeline.gp.fit._fit_restart`, the negative exact marginal log likelihood per point

.. math::

    L_b(θ_b) = \\frac{1}{2M}\\big(ỹ_oᵀ K_b^{-1} ỹ_o + \\log|K_b| + M \\log 2π\\big), \\qquad
    K_b = σ_b² \\exp(E_b) + b² Φ Φᵀ + σ_{n,b}² I,

    E_b = −2 \\sum_{i∈P} \\frac{\\sin^2(π Δ_i / p)}{λ_{b,i}} − \\tfrac12 \\sum_{j∈R} \\frac{Δ_j^2}{ℓ_{b,j}^2}

(the ΦΦᵀ term only with the affine mean, :class:`pipeline.gp.gpytorch_mean.AffineMeanKernel`),
on the same raw parameters θ_b and GPyTorch constraints (softplus, the noise floor, the
lengthscale ``Interval``) and from the same starts. The inputs are shared by all members, so
the squared sines sin²(πΔ_i/p) and squared differences Δ_j² are computed once and every E_b is
one matrix product; each evaluation is one batched Cholesky (GPyTorch's jitter schedule
1e-10, 1e-9, 1e-8 on the members that fail), K⁻¹ from it and the gradient in closed form
(:meth:`BatchedNegMLL.__call__`).

The members are independent (the gradient of Σ_b L_b is every member's own gradient), but they
are not optimised as one sum: each member runs its own quasi-Newton iteration, vectorised over
the batch (:func:`batched_bfgs`): its own dense BFGS inverse Hessian (p = 2 + |P| + |R|
parameters, 9 on the segway; the per-output fit's L-BFGS keeps 50 pairs), direction, step length and
stopping test (max |∂L_b/∂θ_b| ≤ 1e-9, a loss or step change < 1e-12, ``max_iter`` iterations,
1.25 ``max_iter`` evaluations, as torch's L-BFGS), so a member that has converged stops, and one
that steps into a non-PD or NaN region neither stops the others nor mixes its curvature into
theirs. The line search (Armijo, c₁ = 1e-4, doubling a step that is still steep by the Wolfe
curvature test, c₂ = 0.9, else safeguarded quadratic backtracking) differs from the per-output
fit's strong-Wolfe search, so a restart may take another path and, on a multimodal or
numerically flat likelihood, end in another local optimum (tests/test_gp_batched.py measures
the gaps). Each member keeps its best finite evaluation, as the per-output fit does.
Everything runs in the calling process, so the result does not depend on ``FitSettings.workers``.
"""

from __future__ import annotations

import math

import gpytorch
import numpy as np
import torch

from pipeline.gp.kernel import pair_features
from pipeline.gp.lengthscale_prior import LengthscalePrior, lengthscale_prior_of

JITTERS = (1e-10, 1e-9, 1e-8)  # cumulative diagonal jitter, as GPyTorch's psd_safe_cholesky (float64)
TOL_GRAD, TOL_CHANGE, ARMIJO, MAX_BACKTRACKS = 1e-9, 1e-12, 1e-4, 25
WOLFE, MAX_EXPANSIONS = 0.9, 10  # curvature constant c₂ (torch's strong-Wolfe default); doublings per iteration


class BatchedNegMLL:
    """L_b(θ) for a batch of members sharing the inputs x (M, d): targets ``y`` (B, M).

    θ (B, 2 + |P| + |R|) holds the raw [outputscale, noise, periodic λ, RBF ℓ] of each member;
    ``constraints`` map the raw columns to values exactly as the per-output GPyTorch model does.
    """

    def __init__(self, x: torch.Tensor, y: torch.Tensor, periodic_dims, rbf_dims, period: float,
                 constraints: dict, affine_covar: torch.Tensor | None, prior: LengthscalePrior | None = None):
        M = x.shape[0]
        self.prior = prior  # P(θ) added to every member's loss (pipeline.gp.lengthscale_prior); None: ML-II
        self.y, self.M = y, M
        self.nP, self.nR = len(periodic_dims), len(rbf_dims)
        self.features = pair_features(x, x, periodic_dims, rbf_dims, period)  # F (|P| + |R|, M²)
        self.constraints = constraints
        self.affine_covar = affine_covar
        self.eye = torch.eye(M, dtype=x.dtype)

    def values(self, theta: torch.Tensor) -> dict:
        """θ's constrained values: outputscale (B,), noise (B,), periodic (B, |P|), rbf (B, |R|)."""
        return constrained_values(self.constraints, self.nP, self.nR, theta)

    def raw(self, outputscale, noise, periodic, rbf) -> torch.Tensor:
        """The raw θ (B, ·) of these values (each (B,) or (B, ·)); the inverse of :meth:`values`."""
        return raw_parameters(self.constraints, outputscale, noise, periodic, rbf)

    @staticmethod
    def rates(v: dict) -> torch.Tensor:
        """C = [1/λ, 1/ℓ²] (B, |P| + |R|): E = C F."""
        none = v["noise"][:, None][:, :0]  # (B, 0)
        return torch.cat([1 / v["periodic"] if v["periodic"] is not None else none,
                          1 / v["rbf"] ** 2 if v["rbf"] is not None else none], dim=1)

    def kernel(self, v: dict) -> torch.Tensor:
        """K_f = σ² exp(E) (B, M, M), without noise and affine term."""
        B = v["outputscale"].shape[0]
        Kf = torch.exp(self.rates(v) @ self.features)
        Kf = Kf * v["outputscale"][:, None] if Kf.requires_grad else Kf.mul_(v["outputscale"][:, None])
        return Kf.reshape(B, self.M, self.M)

    def covariance(self, v: dict, affine: bool = True) -> torch.Tensor:
        K = self.kernel(v) + v["noise"][:, None, None] * self.eye
        if affine and self.affine_covar is not None:
            K = K + self.affine_covar
        return K

    def __call__(self, theta: torch.Tensor, members: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """L_b and ∂L_b/∂θ_b for the rows ``members`` of the batch (θ: those rows); inf and NaN
        where K_b is not positive definite after the jitter schedule.

        The gradient in closed form: with W = (K⁻¹ − ααᵀ) / (2M), α = K⁻¹ỹ, K_f = σ² exp(E) and
        E = C F (rates C = [1/λ, 1/ℓ²], features F = [−2 sin²(πΔ_P/p), −½ Δ_R²] per pair),
        ∂L/∂σ² = Σ W∘K_f / σ², ∂L/∂σ_n² = tr W, ∂L/∂C = (W∘K_f) Fᵀ; then through C and the
        constraints to θ by autograd (on B × p numbers).
        """
        theta = theta.detach().requires_grad_(True)
        values = self.values(theta)
        rates = self.rates(values)
        v = {k: None if t is None else t.detach() for k, t in values.items()}
        Kf = self.kernel(v)
        K = Kf + self.affine_covar if self.affine_covar is not None else Kf.clone()
        K.diagonal(dim1=-2, dim2=-1).add_(v["noise"][:, None])
        L, info = torch.linalg.cholesky_ex(K)
        bad = (info > 0).nonzero()[:, 0]
        for jitter in JITTERS:  # a member failing round i has K + jitter_i I, as GPyTorch's
            if not len(bad):
                break
            L_bad, info_bad = torch.linalg.cholesky_ex(K[bad] + jitter * self.eye)
            L[bad], info[bad] = L_bad, info_bad
            bad = bad[info_bad > 0]
        ok = info == 0
        if not bool(ok.all()):
            L = torch.where(ok[:, None, None], L, self.eye)  # failed members: a placeholder, loss inf below
        y = self.y[members]
        alpha = torch.cholesky_solve(y[..., None], L)  # (B, M, 1)
        logdet = 2 * torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
        loss = 0.5 * ((y * alpha[..., 0]).sum(-1) + logdet + self.M * math.log(2 * math.pi)) / self.M
        W = torch.cholesky_inverse(L).mT.baddbmm_(alpha, alpha.transpose(1, 2), alpha=-1.0)  # 2M W (K⁻¹ symmetric;
        # its transpose is the row-major view)
        trace = torch.diagonal(W, dim1=-2, dim2=-1).sum(-1)
        WK = W.mul_(Kf).reshape(len(members), -1)  # 2M W∘K_f (B, M²)
        scale = 0.5 / self.M
        # ∂L/∂σ² = Σ W∘K_f / σ², ∂L/∂σ_n² = tr W, ∂L/∂C = (W∘K_f) Fᵀ (E = C F)
        dot = (values["outputscale"] * (WK.sum(-1) / v["outputscale"])).sum() + (values["noise"] * trace).sum()
        dot = scale * (dot + (rates * (WK @ self.features.T)).sum())
        if self.prior is not None:
            prior = self.prior.value_torch(values["periodic"], values["rbf"])  # (B,), differentiable in θ
            loss, dot = loss + prior.detach(), dot + prior.sum()
        (grad,) = torch.autograd.grad(dot, theta)
        finite = ok & torch.isfinite(loss) & torch.isfinite(grad).all(-1)
        loss = torch.where(finite, loss.detach(), torch.tensor(math.inf, dtype=loss.dtype))
        grad = torch.where(finite[:, None], grad, torch.tensor(math.nan, dtype=grad.dtype))
        return loss, grad


def batched_bfgs(f, theta0: torch.Tensor, max_iter: int, max_eval: int | None = None):
    """Minimise every member of f (θ (n, p), members (n,) -> loss (n,), grad (n, p)) from θ0 (B, p)
    by its own BFGS (see the module docstring): returns each member's best finite (θ, loss)
    (loss inf where none was finite), the max |gradient| there, and its iterations and evaluations.

    One evaluation of f per round serves every member still running, at its own trial point:
    a member takes its step when L(θ + t d) ≤ L(θ) + c₁ t ∇Lᵀd (Armijo) and then starts the next
    iteration from d = −H∇L, except that an unshrunk step whose slope is still steep,
    ∇L(θ + t d)ᵀd < c₂ ∇Lᵀd, is kept and t doubled (up to 10 times; a failing trial falls back
    to the kept one); a step that fails Armijo backtracks t. H is the dense BFGS inverse Hessian,
    H ← (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ, ρ = 1/(yᵀs), H₀ = (sᵀy / yᵀy) I after the first
    step, updates with sᵀy ≤ 1e-10 skipped; a stall (loss or step change < 1e-12) resets H to
    that scaled identity once before it stops the member. The first step is t = min(1, 1/‖∇L‖₁),
    as torch's L-BFGS.
    """
    B, n = theta0.shape
    max_eval = max_eval if max_eval is not None else max_iter * 5 // 4
    everyone = torch.arange(B)
    theta = theta0.clone()
    loss, grad = f(theta, everyone)
    best_theta, best_loss, best_grad = theta.clone(), loss.clone(), grad.clone()
    evals = torch.ones(B, dtype=torch.long)
    iters = torch.zeros(B, dtype=torch.long)
    eye = torch.eye(n, dtype=theta.dtype)
    H = eye.repeat(B, 1, 1)
    d, t, gtd = torch.zeros_like(theta), torch.zeros(B, dtype=theta.dtype), torch.zeros(B, dtype=theta.dtype)
    backtracks, expansions = torch.zeros(B, dtype=torch.long), torch.zeros(B, dtype=torch.long)
    kept = torch.zeros(B, dtype=torch.bool)  # a step kept while t doubles: its t, loss, gradient
    kept_t, kept_f, kept_g = torch.zeros_like(t), torch.zeros_like(t), torch.zeros_like(theta)
    reset = torch.zeros(B, dtype=torch.bool)  # H was just reset to γ I
    active = torch.isfinite(loss) & (grad.abs().amax(1) > TOL_GRAD)
    fresh = active.clone()  # members that need a new direction
    while True:
        new = everyone[fresh & active]
        if len(new):
            d[new] = -(H[new] @ grad[new, :, None])[..., 0]
            gtd[new] = (grad[new] * d[new]).sum(-1)
            t[new] = torch.where(iters[new] == 0, torch.clamp(1.0 / grad[new].abs().sum(-1), max=1.0), 1.0)
            backtracks[new], expansions[new], kept[new] = 0, 0, False
            active[new[gtd[new] > -TOL_CHANGE]] = False  # no descent left: stop, as torch's L-BFGS
            fresh[new] = False
        idx = everyone[active]
        if not len(idx):
            break
        trial = theta[idx] + t[idx, None] * d[idx]
        f_t, g_t = f(trial, idx)
        evals[idx] += 1
        better = torch.isfinite(f_t) & (f_t < best_loss[idx])
        b = idx[better]
        best_loss[b], best_theta[b], best_grad[b] = f_t[better], trial[better], g_t[better]
        ok = torch.isfinite(f_t) & (f_t <= loss[idx] + ARMIJO * t[idx] * gtd[idx])
        # sufficient decrease but still steep (∇L(θ + t d)ᵀd < c₂ ∇Lᵀd) on an unshrunk step: keep
        # the point, try 2 t; a later trial that fails falls back to the kept point
        steep = (ok & (backtracks[idx] == 0) & ((g_t * d[idx]).sum(-1) < WOLFE * gtd[idx])
                 & (expansions[idx] < MAX_EXPANSIONS) & (evals[idx] < max_eval))
        e = idx[steep]
        kept_t[e], kept_f[e], kept_g[e], kept[e] = t[e], f_t[steep], g_t[steep], True
        t[e] *= 2
        expansions[e] += 1
        fallback = ~ok & kept[idx]
        ok &= ~steep
        if bool(fallback.any()):
            fb = idx[fallback]
            t[fb] = kept_t[fb]
            f_t, g_t, trial = f_t.clone(), g_t.clone(), trial.clone()
            f_t[fallback], g_t[fallback] = kept_f[fb], kept_g[fb]
            trial[fallback] = theta[fb] + t[fb, None] * d[fb]
        # rejected: shrink t to the minimiser of the quadratic through L(0), L'(0), L(t), in [0.1 t, 0.5 t]
        rejected = ~ok & ~steep & ~fallback
        ok |= fallback
        rest, f_r = idx[rejected], f_t[rejected]
        t_r, g0 = t[rest], gtd[rest]
        quad = -g0 * t_r**2 / (2 * (f_r - loss[rest] - g0 * t_r))
        quad = torch.where(torch.isfinite(quad), quad, 0.1 * t_r)
        t[rest] = torch.minimum(torch.maximum(quad, 0.1 * t_r), 0.5 * t_r)
        backtracks[rest] += 1
        active[rest[(backtracks[rest] >= MAX_BACKTRACKS) | (evals[rest] >= max_eval)]] = False
        # accepted: step, BFGS update of H, stopping tests
        m = idx[ok]
        if len(m):
            step = t[m, None] * d[m]
            yv = g_t[ok] - grad[m]
            ys = (yv * step).sum(-1)
            upd = ys > 1e-10
            first = upd & (iters[m] == 0)
            H[m[first]] = eye * (ys[first] / (yv[first] ** 2).sum(-1))[:, None, None]
            mu, s_u, y_u, r_u = m[upd], step[upd], yv[upd], 1 / ys[upd]
            V = eye - r_u[:, None, None] * s_u[:, :, None] * y_u[:, None, :]  # I − ρ s yᵀ
            H[mu] = V @ H[mu] @ V.transpose(1, 2) + r_u[:, None, None] * s_u[:, :, None] * s_u[:, None, :]
            change = (loss[m] - f_t[ok]).abs()
            theta[m], loss[m], grad[m] = trial[ok], f_t[ok], g_t[ok]
            iters[m] += 1
            stalled = (step.abs().amax(1) <= TOL_CHANGE) | (change < TOL_CHANGE)
            # a stall on a curved-up H restarts from H = γ I once; a stall right after that stops
            restart = stalled & ~reset[m]
            H[m[restart]] = eye * (ys[restart].abs() / (yv[restart] ** 2).sum(-1)).clamp_min(1e-12)[:, None, None]
            reset[m] = restart
            stop = ((g_t[ok].abs().amax(1) <= TOL_GRAD) | (stalled & ~restart)
                    | (iters[m] >= max_iter) | (evals[m] >= max_eval))
            active[m[stop]] = False
            fresh[m] = True
    return best_theta, best_loss, best_grad.abs().amax(1), iters, evals


def fit_batched(x: torch.Tensor, ys: list[torch.Tensor], periodic_dims, rbf_dims, settings, starts: list,
                band, affine_kernel) -> list:
    """All (output, restart) fits of :func:`pipeline.gp.fit.fit_gps` as one batch: ``ys`` the
    standardised targets per output, ``starts`` per output the per-restart (λ, ℓ) starts; returns
    what the per-output path does, per task in output-major order: (hypers dict, loss) or None
    (no finite evaluation, or the affine weights' K not positive definite)."""
    R = len(starts[0])
    y = torch.stack([yo for yo in ys for _ in range(R)])  # (B, M), B = n_out · restarts
    objective = objective_for(x, y, periodic_dims, rbf_dims, settings, band, affine_kernel)
    theta0 = initial_theta(objective, [start for per_output in starts for start in per_output], settings, band)
    theta, loss, *_ = batched_bfgs(objective, theta0, settings.max_iter)
    return fitted_members(objective, theta, loss, periodic_dims, rbf_dims, settings, affine_kernel, x)


def fit_constraints(noise_floor: float, band) -> dict:
    """The per-output fit's GPyTorch constraints of each hyperparameter: softplus (outputscale),
    the noise floor, the lengthscale band (``Interval`` / ``GreaterThan``; softplus where unbounded)."""
    from pipeline.gp.fit import _interval

    positive = gpytorch.constraints.Positive
    return {"outputscale": positive(),
            "noise": gpytorch.constraints.GreaterThan(torch.tensor(noise_floor, dtype=torch.float64)),
            "periodic": _interval(band.periodic) or positive(),
            "rbf": _interval(band.rbf) or positive()}


def constrained_values(constraints: dict, nP: int, nR: int, theta: torch.Tensor) -> dict:
    """Raw θ (B, 2 + |P| + |R|) = [outputscale, noise, periodic λ, RBF ℓ] to their values (None: no such inputs)."""
    c = constraints
    return {"outputscale": c["outputscale"].transform(theta[:, 0]),
            "noise": c["noise"].transform(theta[:, 1]),
            "periodic": c["periodic"].transform(theta[:, 2:2 + nP]) if nP else None,
            "rbf": c["rbf"].transform(theta[:, 2 + nP:]) if nR else None}


def raw_parameters(constraints: dict, outputscale, noise, periodic, rbf) -> torch.Tensor:
    """The raw θ (B, ·) of these values (each (B,) or (B, ·); None: no such inputs); the inverse of
    :func:`constrained_values`."""
    c = constraints
    cols = [c["outputscale"].inverse_transform(outputscale)[:, None], c["noise"].inverse_transform(noise)[:, None]]
    if periodic is not None:
        cols.append(c["periodic"].inverse_transform(periodic))
    if rbf is not None:
        cols.append(c["rbf"].inverse_transform(rbf))
    return torch.cat(cols, dim=1)


def objective_for(x: torch.Tensor, y: torch.Tensor, periodic_dims, rbf_dims, settings, band,
                  affine_kernel) -> BatchedNegMLL:
    """The batch objective of targets ``y`` (B, M) with the per-output fit's constraints (softplus,
    the noise floor, the lengthscale band) and, with an affine mean, its b² Φ Φᵀ term."""
    constraints = fit_constraints(settings.noise_floor, band)
    affine_covar = None
    if affine_kernel is not None:  # b² Φ Φᵀ, as AffineMeanKernel
        with torch.no_grad():
            phi = affine_kernel.features(x)
            affine_covar = affine_kernel.prior_var * phi @ phi.T
    return BatchedNegMLL(x, y, periodic_dims, rbf_dims, settings.period, constraints, affine_covar,
                         lengthscale_prior_of(x, periodic_dims, rbf_dims, settings))


def initial_theta(objective: BatchedNegMLL, starts: list, settings, band) -> torch.Tensor:
    """Raw θ0 (B, p) of the per-member (λ, ℓ) ``starts``: outputscale 1, noise ``noise_init`` (at
    least twice the floor), the lengthscales clipped into the band, as the per-output fit starts."""
    from pipeline.gp.fit import _inside

    f64, B = torch.float64, len(starts)

    def column(k, bounds):
        if starts[0][k] is None:
            return None
        return torch.as_tensor(np.stack([_inside(st[k], bounds) for st in starts]), dtype=f64)

    return objective.raw(torch.ones(B, dtype=f64),
                         torch.full((B,), max(settings.noise_init, 2 * settings.noise_floor), dtype=f64),
                         column(0, band.periodic), column(1, band.rbf))


def fitted_members(objective: BatchedNegMLL, theta: torch.Tensor, loss: torch.Tensor, periodic_dims, rbf_dims,
                   settings, affine_kernel, x: torch.Tensor) -> list:
    """Per member: (hypers dict, loss) at θ (B, p), or None where the loss is not finite or the
    affine weights' K is not positive definite."""
    with torch.no_grad():
        v = objective.values(theta)
        weights = _affine_weights(objective, v, affine_kernel, x) if affine_kernel is not None else None
    results = []
    for b in range(theta.shape[0]):
        if not math.isfinite(float(loss[b])):
            results.append(None)
            continue
        hypers = {"outputscale": float(v["outputscale"][b]), "noise": float(v["noise"][b]),
                  "periodic_lengthscale": [], "period": [], "rbf_lengthscale": []}
        if periodic_dims:
            hypers["periodic_lengthscale"] = v["periodic"][b].tolist()
            hypers["period"] = [float(settings.period)] * len(periodic_dims)
        if rbf_dims:
            hypers["rbf_lengthscale"] = v["rbf"][b].tolist()
        if weights is not None:
            if weights[b] is None:
                results.append(None)
                continue
            hypers["mean"] = affine_kernel.features.raw(weights[b], x.shape[1])
        results.append((hypers, float(loss[b])))
    return results


def _affine_weights(objective: BatchedNegMLL, v: dict, affine_kernel, x: torch.Tensor) -> list:
    """β̄_b = (I/b² + Φᵀ K_b⁻¹ Φ)⁻¹ Φᵀ K_b⁻¹ ỹ_b per member (K_b without the affine part),
    None where K_b is not positive definite (as :meth:`pipeline.gp.fit._TrainingGP.affine_weights`)."""
    K = objective.covariance(v, affine=False)
    L, info = torch.linalg.cholesky_ex(K)
    phi = affine_kernel.features(x)
    out = []
    for b in range(K.shape[0]):
        if int(info[b]) != 0:
            out.append(None)
            continue
        solved = torch.cholesky_solve(torch.cat([phi, objective.y[b][:, None]], dim=1), L[b])
        A = phi.T @ solved[:, :-1] + torch.eye(phi.shape[1], dtype=x.dtype) / affine_kernel.prior_var
        try:
            out.append(torch.linalg.solve(A, phi.T @ solved[:, -1]))
        except RuntimeError:  # singular in floating point: the member is dropped, as the per-output fit's
            out.append(None)
    return out
