"""One member of :class:`pipeline.gp.fit_batched.BatchedNegMLL` in numpy and LAPACK: the objective
the per-output closed-form fit (:mod:`pipeline.gp.fit_closed_form`) evaluates a hundred times per
restart.

The same function and gradient as the batched objective (the module docstring there), written
for one member so that an evaluation is a handful of array calls instead of torch's dispatch and
autograd (a dozen points: about 0.1 ms against 1.4 ms):

.. math::

    L(θ) = \\frac{1}{2M}\\big(ỹᵀ K^{-1} ỹ + \\log|K| + M \\log 2π\\big), \\quad
    K = σ² \\exp(C F) + b² Φ Φᵀ + σ_n² I, \\quad C = [1/λ, 1/ℓ²],

    \\frac{∂L}{∂σ²} = \\frac{Σ W∘K_f}{σ²}, \\quad \\frac{∂L}{∂σ_n²} = \\operatorname{tr} W, \\quad
    \\frac{∂L}{∂C} = (W∘K_f) Fᵀ, \\qquad W = \\frac{K^{-1} − ααᵀ}{2M}, \\ α = K^{-1}ỹ,

then ∂C/∂λ = −1/λ², ∂C/∂ℓ = −2/ℓ³ and the GPyTorch constraints' derivatives to the raw θ, written
out as torch computes them (softplus: z/(z + 1), z = e^θ, and the identity above θ = 20; the
interval's sigmoid: s(1 − s)(hi − lo)). The Cholesky factor follows GPyTorch's jitter schedule;
where it fails the loss is inf and the gradient NaN, as in the batched objective.
"""

from __future__ import annotations

import math

import gpytorch
import numpy as np
import torch
from scipy.linalg import lapack
from scipy.special import expit

from pipeline.gp.fit_batched import JITTERS, BatchedNegMLL

SOFTPLUS_THRESHOLD = 20.0  # torch.nn.Softplus: the identity above it


class ConstraintMap:
    """A GPyTorch constraint's value v(θ) and derivative dv/dθ, elementwise, in numpy."""

    def __init__(self, constraint):
        c = gpytorch.constraints
        self.lower = np.asarray(constraint.lower_bound, dtype=np.float64)
        self.upper = np.asarray(constraint.upper_bound, dtype=np.float64)
        transform = getattr(constraint, "_transform", None)
        self.softplus = type(constraint) in (c.Positive, c.GreaterThan) and isinstance(transform, torch.nn.Softplus)
        sigmoid = type(constraint) is c.Interval and transform is torch.sigmoid
        if not (self.softplus or sigmoid) or not getattr(constraint, "enforced", True):
            raise TypeError(f"no numpy map for the constraint {constraint!r} (softplus Positive/GreaterThan "
                            "or sigmoid Interval only)")
        if self.softplus and (transform.beta != 1 or transform.threshold != SOFTPLUS_THRESHOLD):
            raise TypeError(f"no numpy map for softplus(beta={transform.beta}, threshold={transform.threshold})")

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.softplus:  # log(1 + e^θ) + lo; d/dθ = e^θ / (1 + e^θ)
            above = theta > SOFTPLUS_THRESHOLD
            z = np.exp(np.where(above, 0.0, theta))
            value = np.where(above, theta, np.log1p(z)) + self.lower
            return value, np.where(above, 1.0, z / (z + 1.0))
        s = expit(theta)
        width = self.upper - self.lower
        return s * width + self.lower, (1.0 - s) * s * width


class NegMLL:
    """L(θ) and ∂L/∂θ (the raw [outputscale, noise, periodic λ, RBF ℓ]) of member ``member`` of a
    :class:`BatchedNegMLL`: the same features, targets, constraints and affine term."""

    def __init__(self, batched: BatchedNegMLL, member: int = 0):
        self.features = batched.features.numpy()  # F (|P| + |R|, M²)
        self.y = batched.y[member].numpy().copy()
        self.M, self.nP = batched.M, batched.nP
        self.affine = None if batched.affine_covar is None else batched.affine_covar.numpy()
        c = batched.constraints
        self.maps = [ConstraintMap(c["outputscale"]), ConstraintMap(c["noise"]), ConstraintMap(c["periodic"]),
                     ConstraintMap(c["rbf"])]
        self.log_2pi = self.M * math.log(2 * math.pi)
        self.prior = batched.prior

    def values(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The constrained values [σ², σ_n², λ, ℓ] of θ and their derivatives dv/dθ."""
        nP = self.nP
        parts = [m(theta[sl]) for m, sl in zip(self.maps, (slice(0, 1), slice(1, 2), slice(2, 2 + nP),
                                                                slice(2 + nP, None)))]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def _cholesky(self, K: np.ndarray) -> np.ndarray | None:
        """The lower Cholesky factor of K, or of K + jitter I on GPyTorch's schedule; None if none."""
        L, info = lapack.dpotrf(K, lower=1, clean=0)
        for jitter in JITTERS:
            if info == 0:
                break
            Kj = K.copy()
            Kj.flat[::self.M + 1] += jitter
            L, info = lapack.dpotrf(Kj, lower=1, clean=0)
        return L if info == 0 else None

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """(L(θ), ∂L/∂θ); (inf, NaN) where K is not positive definite after the jitter schedule."""
        with np.errstate(all="ignore"):  # a line search far out: non-finite, reported as such below
            return self._evaluate(theta)

    def _evaluate(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        M, nP = self.M, self.nP
        v, dv = self.values(theta)
        outputscale, noise, lam, ell = v[0], v[1], v[2:2 + nP], v[2 + nP:]
        rates = np.concatenate([1.0 / lam, 1.0 / ell ** 2])
        Kf = np.exp(rates @ self.features).reshape(M, M)
        Kf *= outputscale
        K = Kf + self.affine if self.affine is not None else Kf.copy()
        K.flat[::M + 1] += noise
        L = self._cholesky(K)
        failed = (math.inf, np.full(theta.shape, np.nan))
        if L is None:
            return failed
        alpha, _ = lapack.dpotrs(L, self.y, lower=1)
        loss = 0.5 * (float(self.y @ alpha) + 2.0 * float(np.log(np.diagonal(L)).sum()) + self.log_2pi) / M
        K_inv, _ = lapack.dpotri(L, lower=1)  # the lower triangle of K⁻¹
        K_inv = np.tril(K_inv) + np.tril(K_inv, -1).T
        W = K_inv - np.outer(alpha, alpha)  # 2M W
        trace = float(np.trace(W))
        WK = (W * Kf).reshape(-1)  # 2M W∘K_f
        scale = 0.5 / M
        d_rates = scale * (self.features @ WK)
        d_values = np.concatenate([[scale * float(WK.sum()) / outputscale, scale * trace],
                                   -d_rates[:nP] / lam ** 2, -2.0 * d_rates[nP:] / ell ** 3])
        if self.prior is not None:
            value, d_lam, d_ell = self.prior.value_and_grad(lam, ell)
            loss += value
            d_values[2:2 + nP] += d_lam
            d_values[2 + nP:] += d_ell
        grad = d_values * dv
        if not (math.isfinite(loss) and np.isfinite(grad).all()):
            return failed
        return loss, grad
