"""The product kernel k = σ² · Periodic(angles) · RBF-ARD(rest), in closed form with its gradient.

For one output, with Δ = s − s' (per input coordinate):

.. math::

    k(s, s') = σ² \\exp\\Big(-2 \\sum_{i∈P} \\frac{\\sin^2(π Δ_i / p_i)}{λ_i}
                            - \\tfrac12 \\sum_{j∈R} \\frac{Δ_j^2}{ℓ_j^2}\\Big)

    ∂k/∂s_i = -k \\, \\frac{2π}{p_i λ_i} \\sin(2π Δ_i / p_i)   (i ∈ P),
    \\qquad ∂k/∂s_j = -k \\, Δ_j / ℓ_j^2   (j ∈ R)

which is GPyTorch's ``ScaleKernel(PeriodicKernel * RBFKernel)`` (its periodic lengthscale λ
is not squared).  Hyperparameters are stacked over outputs, so one call evaluates all outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class KernelHypers:
    """Hyperparameters of ``n_out`` independent product kernels (float64 tensors).

    outputscale (n_out,), periodic_lengthscale (n_out, |P|), period (n_out, |P|),
    rbf_lengthscale (n_out, |R|), noise (n_out,); ``periodic_dims`` P and ``rbf_dims`` R
    index the GP input s.
    """

    periodic_dims: tuple[int, ...]
    rbf_dims: tuple[int, ...]
    outputscale: torch.Tensor
    periodic_lengthscale: torch.Tensor
    period: torch.Tensor
    rbf_lengthscale: torch.Tensor
    noise: torch.Tensor

    @property
    def n_out(self) -> int:
        return int(self.outputscale.shape[0])

    def to_dict(self) -> dict:
        return {
            "periodic_dims": list(self.periodic_dims),
            "rbf_dims": list(self.rbf_dims),
            "outputscale": self.outputscale.tolist(),
            "periodic_lengthscale": self.periodic_lengthscale.tolist(),
            "period": self.period.tolist(),
            "rbf_lengthscale": self.rbf_lengthscale.tolist(),
            "noise": self.noise.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "KernelHypers":
        def t(v, rows):
            return torch.tensor(v, dtype=torch.float64).reshape(rows, -1)

        n = len(d["outputscale"])
        return cls(
            periodic_dims=tuple(d["periodic_dims"]),
            rbf_dims=tuple(d["rbf_dims"]),
            outputscale=torch.tensor(d["outputscale"], dtype=torch.float64),
            periodic_lengthscale=t(d["periodic_lengthscale"], n),
            period=t(d["period"], n),
            rbf_lengthscale=t(d["rbf_lengthscale"], n),
            noise=torch.tensor(d["noise"], dtype=torch.float64),
        )


def _exponent_parts(h: KernelHypers, s1: torch.Tensor, s2: torch.Tensor):
    """Periodic angle argument πΔ/p (n_out, Q, M, |P|) and scaled RBF difference terms."""
    P, R = list(h.periodic_dims), list(h.rbf_dims)
    dp = s1[:, None, P] - s2[None, :, P]  # (Q, M, |P|)
    arg = math.pi * dp[None] / h.period[:, None, None, :]
    dr = s1[:, None, R] - s2[None, :, R]  # (Q, M, |R|)
    return arg, dr


def kernel_matrix(h: KernelHypers, s1: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
    """k_o(s1_q, s2_m) for every output o: shape (n_out, Q, M)."""
    arg, dr = _exponent_parts(h, s1, s2)
    exponent = -2.0 * (torch.sin(arg) ** 2 / h.periodic_lengthscale[:, None, None, :]).sum(-1)
    exponent = exponent - 0.5 * ((dr[None] / h.rbf_lengthscale[:, None, None, :]) ** 2).sum(-1)
    return h.outputscale[:, None, None] * torch.exp(exponent)


def kernel_and_grad(h: KernelHypers, s1: torch.Tensor, s2: torch.Tensor):
    """k (n_out, Q, M) and ∂k/∂s1 (n_out, Q, M, d), by the closed form above."""
    arg, dr = _exponent_parts(h, s1, s2)
    k = kernel_matrix(h, s1, s2)
    grad = torch.zeros(k.shape + (s1.shape[-1],), dtype=s1.dtype)
    P, R = list(h.periodic_dims), list(h.rbf_dims)
    if P:
        coef = -2.0 * math.pi / (h.period * h.periodic_lengthscale)  # (n_out, |P|)
        grad[..., P] = k[..., None] * coef[:, None, None, :] * torch.sin(2.0 * arg)
    if R:
        grad[..., R] = -k[..., None] * dr[None] / h.rbf_lengthscale[:, None, None, :] ** 2
    return k, grad
