"""Sparse GP on inducing points Z ⊂ the training inputs (Titsias 2009, GPyTorch's SGPR objective).

Per output, on standardised targets r = (y − μ)/σ_y (constant prior mean), kernel k of
:mod:`pipeline.gp.kernel`, noise σ_n², K_ZZ + ε I = L Lᵀ,
A = L⁻¹ K_ZX / σ_n (m, N) and B = I + A Aᵀ = L_B L_Bᵀ:

.. math::

    α = Σ^{-1} K_{ZX} r / σ_n^2 = L^{-T} B^{-1} A r / σ_n, \\qquad Σ = K_{ZZ} + K_{ZX} K_{XZ} / σ_n^2

    m(s) = μ + σ_y k(s, Z) α, \\qquad
    \\mathrm{var}(s) = σ_y^2 \\big(σ_f^2 − ‖L^{-1} k_Z(s)‖^2 + ‖L_B^{-1} L^{-1} k_Z(s)‖^2\\big)

(the collapsed posterior q(f) of the variational bound; with Z = X it is the exact GP's).
The jitter ε is 0 where the factor succeeds (as GPyTorch's), else 10⁻¹² σ_f², ×10 while it
fails (at most ``JITTER_TRIES`` times). Smooth data fitted with little noise makes K_ZZ nearly
singular (condition numbers of 10¹⁰-10¹³ on the test problems), and then any jitter moves the
bound: 10⁻⁶ σ_n² moved it by 1.5e-4 per point there, 10⁻⁸ σ_f² by 0.05.
The mean has the exact posterior's form with Z in place of the training inputs, so the fast
path (:class:`pipeline.gp.fast.FastMeanJacobian`) evaluates it and its Jacobian unchanged, at
O(m) per query instead of O(N).

Hyperparameters (``SparseSettings.hypers``): ``subset`` keeps the exact GP's fit on the inducing
points (the paper's clustered training set), converted to the full data's standardisation;
``bound`` starts there and runs the same L-BFGS (:func:`pipeline.gp.fit.lbfgs`) on the negative
collapsed bound per point, Z fixed,

.. math::

    −\\frac{F}{N} = \\frac{1}{2N}\\Big(\\frac{‖r‖^2 − ‖L_B^{-1} A r‖^2}{σ_n^2} + \\log|B| + N \\log σ_n^2
                 + N \\log 2π + \\frac{N σ_f^2}{σ_n^2} − ‖A‖_F^2\\Big),

F = log N(r | 0, Q_XX + σ_n² I) − tr(K_XX − Q_XX)/(2σ_n²), Q_XX = K_XZ K_ZZ⁻¹ K_ZX: what GPyTorch's
``InducingPointKernel`` under ``ExactMarginalLogLikelihood`` maximises (tests/test_gp_sparse.py).
One evaluation costs O(N m²); the outputs run in ``workers`` forked processes (same result for
any count).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.gp.kernel import KernelHypers, kernel_and_grad, kernel_matrix
from pipeline.gp.posterior import GPPosterior
from pipeline.parallel import forked_map

JITTER_SCALE, JITTER_TRIES = 1e-12, 6  # K_ZZ's jitter where its factor fails: 1e-12 σ_f², ×10 per failure
ROWS = 1000  # training rows per kernel block (bounds the (n_out, m, rows, d) temporaries)
HYPERS = ("subset", "bound")  # SparseSettings.hypers; pipeline.config.SparseHypers


@dataclass(frozen=True)
class SparseSettings:
    hypers: str = "bound"  # subset: the exact fit on Z | bound: L-BFGS on the collapsed bound from there
    max_iter: int = 50  # L-BFGS iterations on the bound (per output)
    noise_floor: float = 1e-8
    workers: int = 1

    def __post_init__(self):
        if self.hypers not in HYPERS:
            raise ValueError(f"SparseSettings.hypers: {self.hypers!r} is not one of {HYPERS}")


def one_output(h: KernelHypers, o: int) -> KernelHypers:
    """Output ``o``'s hyperparameters as a one-output KernelHypers (constant mean)."""
    return KernelHypers(h.periodic_dims, h.rbf_dims, h.outputscale[o:o + 1], h.periodic_lengthscale[o:o + 1],
                        h.period[o:o + 1], h.rbf_lengthscale[o:o + 1], h.noise[o:o + 1])


def stack_outputs(parts: list[KernelHypers]) -> KernelHypers:
    """The inverse of :func:`one_output` over every output."""
    def cat(name):
        return torch.cat([getattr(p, name) for p in parts])

    p0 = parts[0]
    return KernelHypers(p0.periodic_dims, p0.rbf_dims, cat("outputscale"), cat("periodic_lengthscale"),
                        cat("period"), cat("rbf_lengthscale"), cat("noise"))


def cross_kernel(h: KernelHypers, Z: torch.Tensor, X: torch.Tensor, rows: int = ROWS) -> torch.Tensor:
    """K_ZX (n_out, m, N), built ``rows`` columns at a time."""
    return torch.cat([kernel_matrix(h, Z, X[i:i + rows]) for i in range(0, X.shape[0], rows)], dim=-1)


def _factors(Kzz: torch.Tensor, Kzx: torch.Tensor, outputscale: torch.Tensor, noise: torch.Tensor):
    """L (o, m, m), A = L⁻¹ K_ZX / σ_n (o, m, N), L_B (o, m, m) of the module docstring."""
    eye = torch.eye(Kzz.shape[-1], dtype=torch.float64)
    scale = outputscale.detach()
    jitter = torch.zeros_like(scale)
    for _ in range(JITTER_TRIES + 1):
        L, info = torch.linalg.cholesky_ex(Kzz + jitter[:, None, None] * eye)
        failed = info > 0
        if not bool(failed.any()):
            break
        jitter = torch.where(failed, torch.where(jitter > 0, 10 * jitter, JITTER_SCALE * scale), jitter)
    else:
        raise RuntimeError(f"K_ZZ is not positive definite with a jitter of {jitter.tolist()}")
    A = torch.linalg.solve_triangular(L, Kzx, upper=False) / noise.sqrt()[:, None, None]
    LB = torch.linalg.cholesky(eye + A @ A.mT)
    return L, A, LB


def _bound(Kzz: torch.Tensor, Kzx: torch.Tensor, outputscale: torch.Tensor, noise: torch.Tensor,
           r: torch.Tensor) -> torch.Tensor:
    """−F/N (n_out,) from K_ZZ (o, m, m), K_ZX (o, m, N), σ_f², σ_n² (o,) and r (N, o)."""
    N = Kzx.shape[-1]
    _, A, LB = _factors(Kzz, Kzx, outputscale, noise)
    c = torch.linalg.solve_triangular(LB, A @ r.T[..., None], upper=False)[..., 0]  # L_B⁻¹ A r (o, m)
    quad = ((r**2).sum(0) - (c**2).sum(-1)) / noise
    logdet = 2 * torch.log(torch.diagonal(LB, dim1=-2, dim2=-1)).sum(-1) + N * torch.log(noise)
    trace = N * outputscale / noise - (A**2).sum((-2, -1))
    return 0.5 * (quad + logdet + N * math.log(2 * math.pi) + trace) / N


def neg_bound_per_point(h: KernelHypers, Z: torch.Tensor, X: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """−F/N (n_out,) of the module docstring for standardised targets r (N, n_out); differentiable
    in h's tensors."""
    return _bound(kernel_matrix(h, Z, Z), cross_kernel(h, Z, X), h.outputscale, h.noise, r)


class PairFeatures:
    """F = [−2 sin²(πΔ_P/p), −½ Δ_R²] (|P| + |R|, m·n) of every pair (z_i, x_j), so that one
    output's kernel is σ_f² exp(C F) with C = [1/λ, 1/ℓ²] (one product: what makes each bound
    evaluation of the fit cheap, as in :class:`pipeline.gp.fit_batched.BatchedNegMLL`)."""

    def __init__(self, Z: torch.Tensor, X: torch.Tensor, periodic_dims, rbf_dims, period: torch.Tensor):
        self.shape = (Z.shape[0], X.shape[0])
        diff = Z[:, None, :] - X[None, :, :]  # (m, n, d)
        sin2 = -2 * torch.sin(math.pi * diff[..., list(periodic_dims)] / period) ** 2
        sq = -0.5 * diff[..., list(rbf_dims)] ** 2
        self.F = torch.cat([sin2, sq], -1).reshape(-1, len(periodic_dims) + len(rbf_dims)).T.contiguous()

    def kernel(self, outputscale: torch.Tensor, rates: torch.Tensor) -> torch.Tensor:
        """σ_f² exp(C F) (1, m, n) for one output: outputscale (1,), rates C (|P| + |R|,)."""
        return (outputscale * torch.exp(rates @ self.F)).reshape(1, *self.shape)


class SparseGPPosterior(GPPosterior):
    """The collapsed posterior of ``n_out`` independent sparse GPs: training inputs X (N, d),
    inducing inputs Z (m, d); ``inputs`` and ``alpha`` are Z's, as the fast path reads them."""

    def __init__(self, inputs: np.ndarray, targets: np.ndarray, inducing: np.ndarray, hypers: KernelHypers,
                 y_mean: np.ndarray, y_std: np.ndarray):
        if hypers.mean is not None:
            raise ValueError("a sparse GP has the constant prior mean (hypers.mean must be None)")
        X = torch.as_tensor(np.array(inputs, dtype=np.float64, order="C"))
        self.inputs = torch.as_tensor(np.array(inducing, dtype=np.float64, order="C"))
        self.hypers = hypers
        self.y_mean = torch.as_tensor(np.asarray(y_mean, dtype=np.float64))
        self.y_std = torch.as_tensor(np.asarray(y_std, dtype=np.float64))
        r = (torch.as_tensor(np.array(targets, dtype=np.float64)) - self.y_mean) / self.y_std  # (N, o)
        self.cholesky, A, self.cholesky_B = _factors(kernel_matrix(hypers, self.inputs, self.inputs),
                                                     cross_kernel(hypers, self.inputs, X), hypers.outputscale,
                                                     hypers.noise)
        Ar = (A @ r.T[..., None]) / hypers.noise.sqrt()[:, None, None]  # A r / σ_n (o, m, 1)
        w = torch.cholesky_solve(Ar, self.cholesky_B)  # B⁻¹ A r / σ_n
        self.alpha = torch.linalg.solve_triangular(self.cholesky.mT, w, upper=True)[..., 0]  # (o, m)
        self.n_train = X.shape[0]

    def variance(self, s: np.ndarray) -> np.ndarray:
        """σ_y² (σ_f² − ‖L⁻¹k_Z‖² + ‖L_B⁻¹L⁻¹k_Z‖²) of the latent function, raw units: (Q, n_out)."""
        st = torch.as_tensor(np.asarray(s, dtype=np.float64))
        with torch.no_grad():
            k = kernel_matrix(self.hypers, st, self.inputs).transpose(1, 2)  # (o, m, Q)
            v = torch.linalg.solve_triangular(self.cholesky, k, upper=False)
            w = torch.linalg.solve_triangular(self.cholesky_B, v, upper=False)
            var = self.hypers.outputscale[:, None] - (v**2).sum(1) + (w**2).sum(1)
        return (var.clamp_min(0.0) * self.y_std[:, None] ** 2).T.numpy()


def restandardised(h: KernelHypers, std_from: np.ndarray, std_to: np.ndarray) -> KernelHypers:
    """The same kernel in raw units on targets standardised by ``std_to`` instead of ``std_from``:
    σ_f² and σ_n² × (std_from / std_to)²."""
    ratio = torch.as_tensor((np.asarray(std_from) / np.asarray(std_to)) ** 2, dtype=torch.float64)
    return dataclasses.replace(h, outputscale=h.outputscale * ratio, noise=h.noise * ratio)


def _bound_task(task) -> tuple[KernelHypers, float]:
    """One output's L-BFGS on −F/N from ``start`` (Z fixed): its best finite iterate and value.
    Raw parameters as the exact fit's constant-mean GP: softplus for σ_f², λ, ℓ, and σ_n² =
    floor + softplus."""
    from pipeline.gp.fit import lbfgs

    start, Z, X, r, settings = task
    torch.set_num_threads(1)
    positive = torch.nn.functional.softplus
    floor = settings.noise_floor
    P, R = list(start.periodic_dims), list(start.rbf_dims)
    zz = PairFeatures(Z, Z, P, R, start.period[0])
    zx = PairFeatures(Z, X, P, R, start.period[0])
    y = r[:, None]

    def inverse(v):  # softplus⁻¹
        return v + torch.log(-torch.expm1(-v))

    def split(t: torch.Tensor):
        return positive(t[0:1]), positive(t[1:2]) + floor, positive(t[2:2 + len(P)]), positive(t[2 + len(P):])

    def loss_at(t: torch.Tensor) -> torch.Tensor:
        outputscale, noise, lam, ell = split(t)
        rates = torch.cat([1 / lam, 1 / ell**2])
        return _bound(zz.kernel(outputscale, rates), zx.kernel(outputscale, rates), outputscale, noise, y)[0]

    theta = torch.cat([inverse(start.outputscale), inverse((start.noise - floor).clamp_min(1e-12)),
                       inverse(start.periodic_lengthscale[0]), inverse(start.rbf_lengthscale[0])]).requires_grad_(True)
    optimizer = lbfgs([theta], settings.max_iter)
    with torch.no_grad():
        best = {"loss": float(loss_at(theta)), "theta": None}

    def closure():
        optimizer.zero_grad()
        loss = loss_at(theta)
        value = float(loss.detach())
        if not math.isfinite(value):
            raise RuntimeError("non-finite bound")
        if value < best["loss"]:
            best.update(loss=value, theta=theta.detach().clone())
        loss.backward()
        return loss

    try:
        optimizer.step(closure)
    except RuntimeError:  # non-finite, or a factor not positive definite: keep the best iterate
        pass
    if best["theta"] is None:
        return start, best["loss"]
    with torch.no_grad():
        outputscale, noise, lam, ell = split(best["theta"])
        fitted = dataclasses.replace(start, outputscale=outputscale, noise=noise, periodic_lengthscale=lam[None],
                                     rbf_lengthscale=ell[None])
        # the reported value is the bound of the returned hyperparameters, by the reference formula
        return fitted, float(neg_bound_per_point(fitted, Z, X, y)[0])


def fit_sparse_hypers(inputs: np.ndarray, targets: np.ndarray, inducing: np.ndarray, start: KernelHypers,
                      y_mean: np.ndarray, y_std: np.ndarray, settings: SparseSettings
                      ) -> tuple[KernelHypers, list[float]]:
    """Hyperparameters (on targets standardised by y_mean, y_std) and −F/N per output: ``start``
    itself (``subset``) or L-BFGS on the bound from it (``bound``)."""
    X = torch.as_tensor(np.asarray(inputs, dtype=np.float64))
    Z = torch.as_tensor(np.asarray(inducing, dtype=np.float64))
    r = (torch.as_tensor(np.asarray(targets, dtype=np.float64)) - torch.as_tensor(y_mean)) / torch.as_tensor(y_std)
    if settings.hypers == "subset":
        with torch.no_grad():
            return start, neg_bound_per_point(start, Z, X, r).tolist()
    tasks = [(one_output(start, o), Z, X, r[:, o], settings) for o in range(start.n_out)]
    results = forked_map(_bound_task, tasks, settings.workers)
    return stack_outputs([h for h, _ in results]), [loss for _, loss in results]


def exact_mean_and_jacobian(inputs: np.ndarray, targets: np.ndarray, hypers: KernelHypers, y_mean: np.ndarray,
                            y_std: np.ndarray, query: np.ndarray, rows: int = 250,
                            workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The exact GP's posterior mean (Q, n_out) and Jacobian (Q, n_out, d) at ``query`` with the
    same hyperparameters on all N training points (the reference the sparse posterior is
    measured against): one output per task, O(N²) memory each, in ``workers`` forked processes."""
    r = (np.asarray(targets, dtype=np.float64) - y_mean) / y_std
    tasks = [(np.asarray(inputs, dtype=np.float64), r[:, o], one_output(hypers, o), np.asarray(query, dtype=np.float64),
              rows) for o in range(hypers.n_out)]
    parts = forked_map(_exact_task, tasks, workers)
    means = [y_mean[o] + y_std[o] * m for o, (m, _) in enumerate(parts)]
    jacs = [y_std[o] * j for o, (_, j) in enumerate(parts)]
    return np.stack(means, axis=1), np.stack(jacs, axis=1)


def _exact_task(task) -> tuple[np.ndarray, np.ndarray]:
    """One output's exact posterior mean and Jacobian (standardised units) at the query points."""
    inputs, r, h, query, rows = task
    torch.set_num_threads(1)
    X, q = torch.as_tensor(inputs), torch.as_tensor(query)
    with torch.no_grad():
        K = torch.cat([kernel_matrix(h, X[i:i + rows], X)[0] for i in range(0, X.shape[0], rows)])
        K.diagonal().add_(h.noise[0])
        alpha = torch.cholesky_solve(torch.as_tensor(r)[:, None], torch.linalg.cholesky(K))[:, 0]
        del K
        m, jac = [], []
        for i in range(0, q.shape[0], rows):
            k, grad = kernel_and_grad(h, q[i:i + rows], X)
            m.append(k[0] @ alpha)
            jac.append(torch.einsum("qmd,m->qd", grad[0], alpha))
    return torch.cat(m).numpy(), torch.cat(jac).numpy()
