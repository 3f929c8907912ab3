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
class AffineMeanHypers:
    """The affine prior mean of ``n_out`` outputs, in the raw units of s and y (float64):

    .. math::

        h_o(s) = \\sum_{j} W_{oj} s_j
                 + \\sum_{i∈P} \\big(A_{oi} \\sin(2π s_i/p_{oi}) + B_{oi} \\cos(2π s_i/p_{oi})\\big) + b_o

    weight W (n_out, d), sin A and cos B (n_out, |P|), bias b (n_out,). The fit leaves W zero on
    the periodic inputs P: there the first harmonic stands in for the slope, so h is as periodic
    as the kernel, and affine to first order about any angle.
    """

    weight: torch.Tensor
    sin: torch.Tensor
    cos: torch.Tensor
    bias: torch.Tensor

    def to_dict(self) -> dict:
        return {key: getattr(self, key).tolist() for key in ("weight", "sin", "cos", "bias")}

    @classmethod
    def from_dict(cls, d: dict, n_out: int) -> "AffineMeanHypers":
        def t(key):
            return torch.tensor(d[key], dtype=torch.float64).reshape(n_out, -1)

        return cls(weight=t("weight"), sin=t("sin"), cos=t("cos"), bias=t("bias").reshape(n_out))


@dataclass(frozen=True)
class KernelHypers:
    """Hyperparameters of ``n_out`` independent GPs: product kernel, noise, prior mean (float64).

    outputscale (n_out,), periodic_lengthscale (n_out, |P|), period (n_out, |P|),
    rbf_lengthscale (n_out, |R|), noise (n_out,) act on standardised targets ỹ = (y − μ)/σ;
    ``periodic_dims`` P and ``rbf_dims`` R index the GP input s.

    ``mean`` None is the constant prior mean μ (the targets' mean); else the affine mean of
    :class:`AffineMeanHypers`. Its dict form is the key ``"mean"``: a dict without it (every
    artifact before the affine mean) reads back as the constant mean, and a constant-mean
    dict has no such key.
    """

    periodic_dims: tuple[int, ...]
    rbf_dims: tuple[int, ...]
    outputscale: torch.Tensor
    periodic_lengthscale: torch.Tensor
    period: torch.Tensor
    rbf_lengthscale: torch.Tensor
    noise: torch.Tensor
    mean: AffineMeanHypers | None = None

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
            **({} if self.mean is None else {"mean": self.mean.to_dict()}),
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
            mean=None if d.get("mean") is None else AffineMeanHypers.from_dict(d["mean"], n),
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


def _harmonics(h: KernelHypers, s: torch.Tensor):
    """2π/p (n_out, |P|) and sin, cos of 2π s_P/p (Q, n_out, |P|)."""
    omega = 2 * math.pi / h.period
    a = s[:, None, list(h.periodic_dims)] * omega[None]
    return omega, torch.sin(a), torch.cos(a)


def affine_mean(h: KernelHypers, s: torch.Tensor) -> torch.Tensor:
    """The affine prior mean h(s) of ``h.mean`` (not None), raw units: (Q, n_out)."""
    m = h.mean
    _, sin, cos = _harmonics(h, s)
    return s @ m.weight.T + m.bias + (m.sin * sin + m.cos * cos).sum(-1)


def affine_mean_grad(h: KernelHypers, s: torch.Tensor) -> torch.Tensor:
    """∂h/∂s (Q, n_out, d): W_j, plus (2π/p_j)(A_j cos(2π s_j/p_j) − B_j sin(2π s_j/p_j)) on j ∈ P."""
    m = h.mean
    omega, sin, cos = _harmonics(h, s)
    grad = m.weight.expand(s.shape[0], -1, -1).clone()
    grad[..., list(h.periodic_dims)] += omega * (m.sin * cos - m.cos * sin)
    return grad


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


# Kernel entries (outputs × rows × columns) per block of blocked_kernel_matrix: its temporaries,
# d numbers per entry, then stay in cache. Measured here (one thread, 5000 × 5000, d = 7): blocks of
# 1000 columns took 6.0 s, of 10-20 columns (50 000-100 000 entries) 1.2-1.6 s; the same numbers.
BLOCK_ENTRIES = 50_000


def blocked_kernel_matrix(h: KernelHypers, s1: torch.Tensor, s2: torch.Tensor,
                          entries: int = BLOCK_ENTRIES) -> torch.Tensor:
    """:func:`kernel_matrix` built a block of columns (points of s2) at a time, about ``entries``
    kernel entries per block: the same numbers (each entry's arithmetic does not depend on the
    block), with the (n_out, Q, columns, d) temporaries bounded. Written into one preallocated
    matrix, unless autograd is recording (then the blocks are concatenated)."""
    columns = max(1, entries // (h.n_out * max(1, s1.shape[0])))
    n = s2.shape[0]
    if n <= columns:
        return kernel_matrix(h, s1, s2)
    starts = range(0, n, columns)
    if torch.is_grad_enabled() and any(t.requires_grad for t in (s1, s2, h.outputscale, h.periodic_lengthscale, h.period, h.rbf_lengthscale)):
        return torch.cat([kernel_matrix(h, s1, s2[i:i + columns]) for i in starts], dim=-1)
    out = torch.empty((h.n_out, s1.shape[0], n), dtype=s1.dtype)
    for i in starts:
        out[..., i:i + columns] = kernel_matrix(h, s1, s2[i:i + columns])
    return out


def pair_features(a: torch.Tensor, b: torch.Tensor, periodic_dims, rbf_dims, period) -> torch.Tensor:
    """F = [−2 sin²(πΔ_P/p), −½ Δ_R²] (|P| + |R|, len(a) · len(b)) of every pair (a_i, b_j), Δ = a_i − b_j,
    row-major over (i, j): one output's kernel is σ² exp(C F) with rates C = [1/λ, 1/ℓ²], one product
    per evaluation where the hyperparameters change and the inputs do not (the fits)."""
    diff = a[:, None, :] - b[None, :, :]  # (len a, len b, d)
    sin2 = -2 * torch.sin(math.pi * diff[..., list(periodic_dims)] / period) ** 2
    sq = -0.5 * diff[..., list(rbf_dims)] ** 2
    return torch.cat([sin2, sq], -1).reshape(a.shape[0] * b.shape[0], -1).T.contiguous()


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
