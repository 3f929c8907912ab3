"""The fit's product kernel as one GPyTorch kernel: σ² · Periodic(P) · RBF-ARD(R) in one forward.

.. math::

    k(s, s') = σ² \\exp\\Big(-2 \\sum_{i∈P} \\frac{\\sin^2(π (s_i − s'_i) / p)}{λ_i}
                            - \\tfrac12 \\sum_{j∈R} \\frac{(s_j − s'_j)^2}{ℓ_j^2}\\Big)

the same function, with the same positive (softplus) parametrisation, as GPyTorch's
``ScaleKernel(PeriodicKernel(P) * RBFKernel(R))`` with a fixed period p, but without the three
kernel modules and the lazy product between them: a marginal-likelihood evaluation of the fit
costs about 30 % less. (The reference path, :mod:`pipeline.gp.gpytorch_reference`, keeps
GPyTorch's own kernels; tests check that both give the same matrix.) Either lengthscale may
carry another constraint (the fit's bounds: a GPyTorch ``Interval``) in place of ``Positive``.
"""

from __future__ import annotations

import math

import gpytorch
import torch
from gpytorch.constraints import Positive


def _positive(raw_name: str, doc: str) -> property:
    """The constrained value of the raw parameter ``raw_name``; assigning sets the raw value."""

    def get(self) -> torch.Tensor:
        return getattr(self, f"{raw_name}_constraint").transform(getattr(self, raw_name))

    def set(self, value) -> None:
        raw = getattr(self, raw_name)
        value = torch.as_tensor(value, dtype=raw.dtype).reshape(raw.shape)
        raw.data.copy_(getattr(self, f"{raw_name}_constraint").inverse_transform(value))

    return property(get, set, doc=doc)


class PeriodicRBFKernel(gpytorch.kernels.Kernel):
    """σ² Periodic(periodic_dims; fixed ``period``) × RBF-ARD(rbf_dims), for float64 inputs."""

    def __init__(self, periodic_dims, rbf_dims, period: float, periodic_lengthscale_constraint=None,
                 rbf_lengthscale_constraint=None):
        super().__init__()
        self.periodic_dims, self.rbf_dims = list(periodic_dims), list(rbf_dims)
        self.period = float(period)
        self.register_parameter("raw_outputscale", torch.nn.Parameter(torch.zeros(())))
        self.register_constraint("raw_outputscale", Positive())
        if self.periodic_dims:
            self.register_parameter("raw_periodic_lengthscale",
                                    torch.nn.Parameter(torch.zeros(len(self.periodic_dims))))
            self.register_constraint("raw_periodic_lengthscale", periodic_lengthscale_constraint or Positive())
        if self.rbf_dims:
            self.register_parameter("raw_rbf_lengthscale", torch.nn.Parameter(torch.zeros(len(self.rbf_dims))))
            self.register_constraint("raw_rbf_lengthscale", rbf_lengthscale_constraint or Positive())

    outputscale = _positive("raw_outputscale", "σ²")
    periodic_lengthscale = _positive("raw_periodic_lengthscale", "λ (|P|,)")
    rbf_lengthscale = _positive("raw_rbf_lengthscale", "ℓ (|R|,)")

    def forward(self, x1: torch.Tensor, x2: torch.Tensor, diag: bool = False, **params) -> torch.Tensor:
        scale = self.outputscale
        if diag:  # stationary: k(s, s) = σ²
            return scale.expand(x1.shape[:-1])
        exponent = torch.zeros(x1.shape[:-1] + x2.shape[-2:-1], dtype=x1.dtype)
        if self.periodic_dims:
            w = math.pi / self.period
            diff = x1[..., :, None, self.periodic_dims] - x2[..., None, :, self.periodic_dims]
            exponent = exponent - 2 * (torch.sin(w * diff) ** 2 / self.periodic_lengthscale).sum(-1)
        if self.rbf_dims:
            z1, z2 = x1[..., self.rbf_dims] / self.rbf_lengthscale, x2[..., self.rbf_dims] / self.rbf_lengthscale
            centre = z1.mean(-2, keepdim=True)  # as GPyTorch's sq_dist: centring keeps ‖z‖² small
            z1, z2 = z1 - centre, z2 - centre
            sq = (z1**2).sum(-1)[..., :, None] + (z2**2).sum(-1)[..., None, :] - 2 * z1 @ z2.transpose(-1, -2)
            exponent = exponent - 0.5 * sq.clamp_min(0)
        return scale * torch.exp(exponent)
