"""The product kernel k = σ² · Periodic(angles) · RBF-ARD(rest), in closed form with its gradient.

For one output, with Δ = s − s' (per input coordinate):

.. math::

    k(s, s') = σ² \\exp\\Big(-2 \\sum_{i∈P} \\frac{\\sin^2(π Δ_i / p_i)}{λ_i}
                            - \\tfrac12 \\sum_{j∈R} \\frac{Δ_j^2}{ℓ_j^2}\\Big)

    ∂k/∂s_i = -k \\, \\frac{2π}{p_i λ_i} \\sin(2π Δ_i / p_i)   (i ∈ P),
    \\qquad ∂k/∂s_j = -k \\, Δ_j / ℓ_j^2   (j ∈ R)

which is GPyTorch's ``ScaleKernel(PeriodicKernel * RBFKernel)`` (its periodic lengthscale λ
is not squared).  Hyperparameters are stacked over outputs, so one call evaluates all outputs.

Near Δ_i = 0, sin²(πΔ_i/p_i) ≈ (πΔ_i/p_i)², so a periodic input acts like an RBF input of
lengthscale ℓ_i = p_i √λ_i / (2π): :func:`lengthscales_in_spread` and the fit's bounds use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class KernelHypers:
    """Hyperparameters of ``n_out`` independent GPs: product kernel, noise, prior mean (float64).

    outputscale (n_out,), periodic_lengthscale (n_out, |P|), period (n_out, |P|),
    rbf_lengthscale (n_out, |R|), noise (n_out,) act on standardised targets ỹ = (y − μ)/σ;
    ``periodic_dims`` P and ``rbf_dims`` R index the GP input s.

    The prior mean is the constant μ (the targets' mean) when ``mean_weight`` is None, else the
    affine m(s) = W s + b with mean_weight W (n_out, d) and mean_bias b (n_out,) in the raw
    units of s and y. A dict without the mean keys (every artifact before the affine mean)
    reads back as the constant mean, and a constant-mean dict has no mean keys.
    """

    periodic_dims: tuple[int, ...]
    rbf_dims: tuple[int, ...]
    outputscale: torch.Tensor
    periodic_lengthscale: torch.Tensor
    period: torch.Tensor
    rbf_lengthscale: torch.Tensor
    noise: torch.Tensor
    mean_weight: torch.Tensor | None = None
    mean_bias: torch.Tensor | None = None

    def __post_init__(self):
        if (self.mean_weight is None) != (self.mean_bias is None):
            raise ValueError("KernelHypers: mean_weight and mean_bias go together (both or neither)")

    @property
    def n_out(self) -> int:
        return int(self.outputscale.shape[0])

    @property
    def affine_mean(self) -> bool:
        return self.mean_weight is not None

    def to_dict(self) -> dict:
        return {
            "periodic_dims": list(self.periodic_dims),
            "rbf_dims": list(self.rbf_dims),
            "outputscale": self.outputscale.tolist(),
            "periodic_lengthscale": self.periodic_lengthscale.tolist(),
            "period": self.period.tolist(),
            "rbf_lengthscale": self.rbf_lengthscale.tolist(),
            "noise": self.noise.tolist(),
            **({"mean_weight": self.mean_weight.tolist(), "mean_bias": self.mean_bias.tolist()}
               if self.affine_mean else {}),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "KernelHypers":
        def t(v, rows):
            return torch.tensor(v, dtype=torch.float64).reshape(rows, -1)

        n = len(d["outputscale"])
        weight, bias = d.get("mean_weight"), d.get("mean_bias")
        return cls(
            periodic_dims=tuple(d["periodic_dims"]),
            rbf_dims=tuple(d["rbf_dims"]),
            outputscale=torch.tensor(d["outputscale"], dtype=torch.float64),
            periodic_lengthscale=t(d["periodic_lengthscale"], n),
            period=t(d["period"], n),
            rbf_lengthscale=t(d["rbf_lengthscale"], n),
            noise=torch.tensor(d["noise"], dtype=torch.float64),
            mean_weight=None if weight is None else t(weight, n),
            mean_bias=None if bias is None else torch.tensor(bias, dtype=torch.float64),
        )

    def equivalent_lengthscales(self, d: int) -> torch.Tensor:
        """Every input's lengthscale (n_out, d): ℓ_j on RBF inputs, p_i √λ_i / (2π) on periodic
        ones (the RBF lengthscale the periodic factor matches for small Δ); NaN on unused inputs."""
        out = torch.full((self.n_out, d), float("nan"), dtype=torch.float64)
        out[:, list(self.periodic_dims)] = self.period * self.periodic_lengthscale.sqrt() / (2 * math.pi)
        out[:, list(self.rbf_dims)] = self.rbf_lengthscale
        return out


def input_spread(inputs) -> torch.Tensor:
    """The per-input standard deviation of the training inputs (d,), the unit of the fit's
    lengthscale bounds (floored at 1e-3, as a constant input has none)."""
    return torch.as_tensor(inputs, dtype=torch.float64).std(0, correction=0).clamp_min(1e-3)


def lengthscales_in_spread(h: KernelHypers, inputs) -> list[list[float]]:
    """Per output, every input's (equivalent) lengthscale over that input's training std:
    what ``lengthscale_bounds`` constrains, for the fit's meta."""
    s = torch.as_tensor(inputs, dtype=torch.float64)
    return (h.equivalent_lengthscales(s.shape[1]) / input_spread(s)).tolist()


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
