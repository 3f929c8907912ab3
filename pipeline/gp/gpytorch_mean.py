"""The affine prior mean as GPyTorch modules: its features, and the kernel it adds when its
weights are integrated out.

.. math::

    h̃(s) = β · φ(s), \\qquad
    φ(s) = [\\sin(2π s_P / p), \\cos(2π s_P / p), (s_R − \\bar s_R) / σ_R, 1]

(2|P| + |R| + 1 features): affine in the non-periodic inputs R, a first harmonic in the periodic
ones P, so the mean is as 2π-periodic as the kernel, and affine to first order about any angle.
With the prior β ~ N(0, b² I), the GP ỹ ~ GP(β · φ, k) is the zero-mean GP with kernel
k + b² φ(s) · φ(s') (:class:`AffineMeanKernel`), and its posterior mean is that of the GP with
mean β̄ · φ and kernel k, β̄ = (I/b² + Φᵀ K⁻¹ Φ)⁻¹ Φᵀ K⁻¹ ỹ (Rasmussen & Williams, eq. 2.41).
"""

from __future__ import annotations

import math

import gpytorch
import torch


class AffineFeatures(torch.nn.Module):
    """φ(s) (…, F) for inputs (…, d): [sin(ω s_P), cos(ω s_P), (s_R − centre)/scale, 1]."""

    def __init__(self, periodic_dims, rbf_dims, period: float, centre: torch.Tensor, scale: torch.Tensor):
        super().__init__()
        self.periodic_dims, self.rbf_dims = list(periodic_dims), list(rbf_dims)
        self.omega = 2 * math.pi / float(period)
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float64))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float64))

    @property
    def n_features(self) -> int:
        return 2 * len(self.periodic_dims) + len(self.rbf_dims) + 1

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.omega * x[..., self.periodic_dims]
        z = (x[..., self.rbf_dims] - self.centre) / self.scale
        return torch.cat([torch.sin(a), torch.cos(a), z, torch.ones_like(x[..., :1])], dim=-1)

    def raw(self, beta: torch.Tensor, d: int) -> dict:
        """β (F,) as AffineMeanHypers' fields in s's raw units (targets still standardised):
        weight (d,) zero on P, sin (|P|,), cos (|P|,), bias."""
        nP, nR = len(self.periodic_dims), len(self.rbf_dims)
        slope = beta[2 * nP:2 * nP + nR] / self.scale
        weight = torch.zeros(d, dtype=beta.dtype)
        weight[self.rbf_dims] = slope
        return {"weight": weight.tolist(), "sin": beta[:nP].tolist(), "cos": beta[nP:2 * nP].tolist(),
                "bias": float(beta[-1] - (slope * self.centre).sum())}


class AffineMeanKernel(gpytorch.kernels.Kernel):
    """b² φ(s) · φ(s'): the covariance an affine mean with weights β ~ N(0, b² I) adds (no
    learnt parameters)."""

    def __init__(self, features: AffineFeatures, prior_std: float):
        super().__init__()
        self.features, self.prior_var = features, float(prior_std) ** 2

    def forward(self, x1, x2, diag: bool = False, **params):
        f1, f2 = self.features(x1), self.features(x2)
        if diag:
            return self.prior_var * (f1 * f2).sum(-1)
        return self.prior_var * f1 @ f2.transpose(-1, -2)
