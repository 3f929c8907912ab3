"""A log-normal prior on every lengthscale relative to its input's spread (``FitSettings.lengthscale_prior``).

For each input j with training std σ_j (:func:`pipeline.gp.kernel.input_spread`) and (equivalent)
lengthscale ℓ_j (an RBF input's ℓ; a periodic input's p √λ / (2π)), with (μ, s) = (median, log_std),

.. math::

    z_j = \\ln\\frac{ℓ_j}{μ σ_j} \\sim N(0, s^2), \\qquad
    P(θ) = \\frac{1}{M} \\sum_j \\frac{z_j^2}{2 s^2},

and the fit minimises L(θ) + P(θ): the per-point negative marginal likelihood plus −log p(ℓ)/M
(the constants dropped; the Jacobian of the log transform is not included, so this is the
density of z, a MAP estimate in ln ℓ). With M points the prior weighs 1/M per unit of z², so it
decides a fit on a handful of points and fades as data come in.

Why: with few points the constant-mean fit prunes inputs rather than collapsing them. At 8
segway points ML-II sends most lengthscales to 1e4-1e15 × σ_j, the inputs' included (B ≈ 0: the
model says the wheels do not move the robot), where a lower bound does not reach and an upper
bound at 10 × σ_j breaks the fits that work (they use 2-700 × σ_j). A prior pulls a pruned input
back by a force that grows with ln ℓ, and leaves a well-determined lengthscale where the data put it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.gp.kernel import input_spread


@dataclass(frozen=True)
class LengthscalePrior:
    """P(θ) of the module docstring for one fit: ln(μ σ_j) per periodic and RBF input, s, p, M."""

    log_unit_periodic: np.ndarray  # ln(μ σ_j), j ∈ P (|P|,)
    log_unit_rbf: np.ndarray  # ln(μ σ_j), j ∈ R (|R|,)
    log_std: float  # s
    period: float  # p
    points: int  # M

    @classmethod
    def of(cls, inputs, periodic_dims, rbf_dims, median: float, log_std: float, period: float) -> LengthscalePrior:
        """The prior of a fit on ``inputs`` (M, d), median μ × each input's std, ln-std s."""
        if not (median > 0 and log_std > 0):
            raise ValueError(f"lengthscale prior: need median > 0 and log_std > 0, got {median}, {log_std}")
        unit = np.log(median * input_spread(inputs).numpy())
        return cls(unit[list(periodic_dims)], unit[list(rbf_dims)], float(log_std), float(period), len(inputs))

    def _scale(self) -> float:
        return 1.0 / (self.log_std ** 2 * self.points)

    def value_and_grad(self, lam: np.ndarray, ell: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """P and ∂P/∂λ (|P|,), ∂P/∂ℓ (|R|,) at periodic λ and RBF ℓ (numpy; the closed-form engine)."""
        z_p = 0.5 * np.log(lam) + math.log(self.period / (2 * math.pi)) - self.log_unit_periodic
        z_r = np.log(ell) - self.log_unit_rbf
        c = self._scale()
        return 0.5 * c * float(z_p @ z_p + z_r @ z_r), c * z_p * 0.5 / lam, c * z_r / ell

    def value_torch(self, lam: torch.Tensor | None, ell: torch.Tensor | None) -> torch.Tensor:
        """P per batch member from λ (B, |P|) and ℓ (B, |R|) (torch, differentiable; None: no such inputs)."""
        total = 0.0
        if lam is not None and lam.shape[-1]:
            z = 0.5 * torch.log(lam) + math.log(self.period / (2 * math.pi)) - torch.as_tensor(self.log_unit_periodic)
            total = total + (z ** 2).sum(-1)
        if ell is not None and ell.shape[-1]:
            z = torch.log(ell) - torch.as_tensor(self.log_unit_rbf)
            total = total + (z ** 2).sum(-1)
        return 0.5 * self._scale() * total


def lengthscale_prior_of(inputs, periodic_dims, rbf_dims, settings) -> LengthscalePrior | None:
    """The prior of ``settings.lengthscale_prior`` (median, log_std) for a fit on ``inputs``, or None."""
    if settings.lengthscale_prior is None:
        return None
    median, log_std = settings.lengthscale_prior
    return LengthscalePrior.of(inputs, periodic_dims, rbf_dims, median, log_std, settings.period)
