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
One evaluation costs O(N m²): the value and its gradient in closed form
(:mod:`pipeline.gp.sparse_bound_numpy`, three O(N m²) products, against autograd's five; the
value is the formula above, the gradient agrees with autograd through it, tested); the outputs
run in ``workers`` forked processes (same result for any count).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.gp.kernel import KernelHypers, blocked_kernel_matrix, kernel_matrix, pair_features
from pipeline.gp.posterior import GPPosterior
from pipeline.parallel import forked_map

JITTER_SCALE, JITTER_TRIES = 1e-12, 6  # K_ZZ's jitter where its factor fails: 1e-12 σ_f², ×10 per failure
HYPERS = ("subset", "bound")  # SparseSettings.hypers; pipeline.config.SparseHypers

log = logging.getLogger(__name__)


class FactorError(RuntimeError):
    """K_ZZ (+ its jitter) or B is not positive definite."""


@dataclass(frozen=True)
class SparseSettings:
    hypers: str = "bound"  # subset: the exact fit on Z | bound: L-BFGS on the collapsed bound from there
    max_iter: int = 50  # L-BFGS iterations on the bound (per output)
    noise_floor: float = 1e-8
    workers: int = 1
    lengthscale_bounds: tuple[float, float] | None = None  # the exact fit's band (× each input's std on Z)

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


def _factors(Kzz: torch.Tensor, Kzx: torch.Tensor, outputscale: torch.Tensor, noise: torch.Tensor,
             jitter: torch.Tensor | None = None):
    """L (o, m, m), A = L⁻¹ K_ZX / σ_n (o, m, N), L_B (o, m, m) of the module docstring, and the
    jitter ε (o,) on K_ZZ: the given one (FactorError where it does not suffice), or with None the
    module docstring's schedule."""
    eye = torch.eye(Kzz.shape[-1], dtype=torch.float64)
    if jitter is None:
        tried = torch.zeros_like(outputscale.detach())
        for _ in range(JITTER_TRIES + 1):
            L, info = torch.linalg.cholesky_ex(Kzz + tried[:, None, None] * eye)
            failed = info > 0
            if not bool(failed.any()):
                break
            last = tried
            tried = torch.where(failed, torch.where(tried > 0, 10 * tried, JITTER_SCALE * outputscale.detach()), tried)
        else:
            raise FactorError(f"K_ZZ is not positive definite with a jitter of {last.tolist()}")
        jitter = tried
    else:
        L, info = torch.linalg.cholesky_ex(Kzz + jitter[:, None, None] * eye)
        if bool((info > 0).any()):
            raise FactorError(f"K_ZZ is not positive definite with its jitter {jitter.tolist()}")
    A = torch.linalg.solve_triangular(L, Kzx, upper=False) / noise.sqrt()[:, None, None]
    LB, info = torch.linalg.cholesky_ex(eye + A @ A.mT)
    if bool((info > 0).any()):
        raise FactorError("I + A Aᵀ is not positive definite (rounding)")
    return L, A, LB, jitter


def _bound(Kzz: torch.Tensor, Kzx: torch.Tensor, outputscale: torch.Tensor, noise: torch.Tensor,
           r: torch.Tensor, jitter: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """−F/N (n_out,) from K_ZZ (o, m, m), K_ZX (o, m, N), σ_f², σ_n² (o,) and r (N, o); and the jitter."""
    N = Kzx.shape[-1]
    _, A, LB, jitter = _factors(Kzz, Kzx, outputscale, noise, jitter)
    c = torch.linalg.solve_triangular(LB, A @ r.T[..., None], upper=False)[..., 0]  # L_B⁻¹ A r (o, m)
    quad = ((r**2).sum(0) - (c**2).sum(-1)) / noise
    logdet = 2 * torch.log(torch.diagonal(LB, dim1=-2, dim2=-1)).sum(-1) + N * torch.log(noise)
    trace = N * outputscale / noise - (A**2).sum((-2, -1))
    return 0.5 * (quad + logdet + N * math.log(2 * math.pi) + trace) / N, jitter


def neg_bound_per_point(h: KernelHypers, Z: torch.Tensor, X: torch.Tensor, r: torch.Tensor,
                        jitter: torch.Tensor | None = None) -> torch.Tensor:
    """−F/N (n_out,) of the module docstring for standardised targets r (N, n_out); differentiable
    in h's tensors. ``jitter`` (n_out,): K_ZZ's, else the module docstring's schedule."""
    return _bound(kernel_matrix(h, Z, Z), blocked_kernel_matrix(h, Z, X), h.outputscale, h.noise, r, jitter)[0]


class SparseGPPosterior(GPPosterior):
    """The collapsed posterior of ``n_out`` independent sparse GPs: training inputs X (N, d),
    inducing inputs Z (m, d); ``inputs`` and ``alpha`` are Z's, as the fast path reads them.
    ``jitter`` (n_out,): K_ZZ's (the fit's, from the record), else the module docstring's schedule.
    ``cholesky_zz`` factors K_ZZ + ε I and ``cholesky_b`` B (there is no factor of K + σ_n² I)."""

    def __init__(self, inputs: np.ndarray, targets: np.ndarray, inducing: np.ndarray, hypers: KernelHypers,
                 y_mean: np.ndarray, y_std: np.ndarray, jitter: np.ndarray | None = None):
        if hypers.mean is not None:
            raise ValueError("a sparse GP has the constant prior mean (hypers.mean must be None)")
        X = torch.as_tensor(np.array(inputs, dtype=np.float64, order="C"))
        self.inputs = torch.as_tensor(np.array(inducing, dtype=np.float64, order="C"))
        self.hypers = hypers
        self.y_mean = torch.as_tensor(np.asarray(y_mean, dtype=np.float64))
        self.y_std = torch.as_tensor(np.asarray(y_std, dtype=np.float64))
        r = (torch.as_tensor(np.array(targets, dtype=np.float64)) - self.y_mean) / self.y_std  # (N, o)
        given = None if jitter is None else torch.as_tensor(np.asarray(jitter, dtype=np.float64))
        self.cholesky_zz, A, self.cholesky_b, self.jitter = _factors(
            kernel_matrix(hypers, self.inputs, self.inputs), blocked_kernel_matrix(hypers, self.inputs, X),
            hypers.outputscale, hypers.noise, given)
        Ar = (A @ r.T[..., None]) / hypers.noise.sqrt()[:, None, None]  # A r / σ_n (o, m, 1)
        w = torch.cholesky_solve(Ar, self.cholesky_b)  # B⁻¹ A r / σ_n
        self.alpha = torch.linalg.solve_triangular(self.cholesky_zz.mT, w, upper=True)[..., 0]  # (o, m)
        self.n_train = X.shape[0]

    def variance(self, s: np.ndarray) -> np.ndarray:
        """σ_y² (σ_f² − ‖L⁻¹k_Z‖² + ‖L_B⁻¹L⁻¹k_Z‖²) of the latent function, raw units: (Q, n_out)."""
        st = torch.as_tensor(np.asarray(s, dtype=np.float64))
        with torch.no_grad():
            k = kernel_matrix(self.hypers, st, self.inputs).transpose(1, 2)  # (o, m, Q)
            v = torch.linalg.solve_triangular(self.cholesky_zz, k, upper=False)
            w = torch.linalg.solve_triangular(self.cholesky_b, v, upper=False)
            var = self.hypers.outputscale[:, None] - (v**2).sum(1) + (w**2).sum(1)
        return (var.clamp_min(0.0) * self.y_std[:, None] ** 2).T.numpy()


def restandardised(h: KernelHypers, std_from: np.ndarray, std_to: np.ndarray, noise_floor: float = 0.0) -> KernelHypers:
    """The same kernel in raw units on targets standardised by ``std_to`` instead of ``std_from``:
    σ_f² and σ_n² × (std_from / std_to)², the noise kept at least ``noise_floor``."""
    ratio = torch.as_tensor((np.asarray(std_from) / np.asarray(std_to)) ** 2, dtype=torch.float64)
    return dataclasses.replace(h, outputscale=h.outputscale * ratio, noise=(h.noise * ratio).clamp_min(noise_floor))


def _bound_task(task) -> tuple[KernelHypers, float, float]:
    """One output's L-BFGS on −F/N from ``start`` (Z fixed, K_ZZ's jitter fixed at the start's, so
    the objective is one smooth function): its best finite iterate, that bound and the jitter. The
    raw parameters and constraints are the exact fit's (:func:`pipeline.gp.fit_batched.fit_constraints`:
    softplus, the noise floor, the lengthscale band); each evaluation is the closed form of
    :class:`pipeline.gp.sparse_bound_numpy.NegBound` (value and gradient, no autograd)."""
    from pipeline.gp.fit import _inside, lbfgs_best_iterate, lengthscale_band
    from pipeline.gp.fit_batched import constrained_values, fit_constraints, raw_parameters
    from pipeline.gp.sparse_bound_numpy import NegBound

    start, Z, X, r, settings = task
    torch.set_num_threads(1)
    P, R = list(start.periodic_dims), list(start.rbf_dims)
    period = start.period[0]
    band = lengthscale_band(Z.numpy(), P, R, settings.lengthscale_bounds, float(period[0]) if P else 1.0)
    constraints = fit_constraints(settings.noise_floor, band)
    y = r[:, None]
    _, jitter = _bound(kernel_matrix(start, Z, Z), blocked_kernel_matrix(start, Z, X), start.outputscale,
                       start.noise, y)
    evaluate = NegBound(pair_features(Z, Z, P, R, period).numpy(), pair_features(X, Z, P, R, period).numpy(),
                        r.numpy(), float(jitter[0]), constraints, len(P), FactorError)

    lam = start.periodic_lengthscale if P else None
    ell = start.rbf_lengthscale if R else None
    theta0 = raw_parameters(constraints, start.outputscale, start.noise,
                            None if lam is None else torch.as_tensor(_inside(lam.numpy(), band.periodic)),
                            None if ell is None else torch.as_tensor(_inside(ell.numpy(), band.rbf)))[0]
    theta, _ = lbfgs_best_iterate(theta0.numpy(), evaluate, settings.max_iter, stops=(FactorError,))
    if theta is None:
        log.warning("sparse GP: the bound is not finite at its start; the start's hyperparameters are kept")
        return start, float(neg_bound_per_point(start, Z, X, y)[0]), float(jitter[0])
    with torch.no_grad():
        v = constrained_values(constraints, len(P), len(R), torch.as_tensor(theta)[None])
        fitted = dataclasses.replace(start, outputscale=v["outputscale"], noise=v["noise"],
                                     periodic_lengthscale=v["periodic"] if P else start.periodic_lengthscale,
                                     rbf_lengthscale=v["rbf"] if R else start.rbf_lengthscale)
        # the reported value: the bound of the returned hyperparameters by the reference formula
        return fitted, float(neg_bound_per_point(fitted, Z, X, y, jitter)[0]), float(jitter[0])


def fit_sparse_hypers(inputs: np.ndarray, targets: np.ndarray, inducing: np.ndarray, start: KernelHypers,
                      y_mean: np.ndarray, y_std: np.ndarray, settings: SparseSettings
                      ) -> tuple[KernelHypers, list[float], list[float]]:
    """Hyperparameters (on targets standardised by y_mean, y_std), −F/N per output and K_ZZ's
    jitter per output: ``start`` itself (``subset``) or L-BFGS on the bound from it (``bound``)."""
    X = torch.as_tensor(np.asarray(inputs, dtype=np.float64))
    Z = torch.as_tensor(np.asarray(inducing, dtype=np.float64))
    r = (torch.as_tensor(np.asarray(targets, dtype=np.float64)) - torch.as_tensor(y_mean)) / torch.as_tensor(y_std)
    if settings.hypers == "subset":
        with torch.no_grad():
            bound, jitter = _bound(kernel_matrix(start, Z, Z), blocked_kernel_matrix(start, Z, X), start.outputscale,
                                   start.noise, r)
        return start, bound.tolist(), jitter.tolist()
    tasks = [(one_output(start, o), Z, X, r[:, o], settings) for o in range(start.n_out)]
    results = forked_map(_bound_task, tasks, settings.workers)
    return (stack_outputs([h for h, _, _ in results]), [b for _, b, _ in results],
            [j for _, _, j in results])


def exact_mean_and_jacobian(inputs: np.ndarray, targets: np.ndarray, hypers: KernelHypers, y_mean: np.ndarray,
                            y_std: np.ndarray, query: np.ndarray, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The exact GP's posterior mean (Q, n_out) and Jacobian (Q, n_out, d) at ``query`` with the
    same hyperparameters on all N training points (the reference the sparse posterior is measured
    against): :class:`pipeline.gp.posterior.GPPosterior` of one output per task, O(N²) memory
    each, in ``workers`` forked processes."""
    tasks = [(np.asarray(inputs, dtype=np.float64), np.asarray(targets, dtype=np.float64)[:, o:o + 1],
              one_output(hypers, o), y_mean[o:o + 1], y_std[o:o + 1], np.asarray(query, dtype=np.float64))
             for o in range(hypers.n_out)]
    parts = forked_map(_exact_task, tasks, workers)
    return np.concatenate([m for m, _ in parts], axis=1), np.concatenate([j for _, j in parts], axis=1)


def _exact_task(task) -> tuple[np.ndarray, np.ndarray]:
    inputs, targets, h, y_mean, y_std, query = task
    torch.set_num_threads(1)
    return GPPosterior(inputs, targets, h, y_mean, y_std).mean_and_jacobian(query)
