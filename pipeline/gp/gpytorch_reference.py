"""The GP posterior through GPyTorch's prediction code, differentiated by autograd: the reference.

Used by the benchmark (the paper's "generic GP path") and by tests against the closed forms.
"""

from __future__ import annotations

import math

import gpytorch
import torch

from pipeline.gp.kernel import KernelHypers
from pipeline.gp.posterior import GPPosterior


class StockExactGP(gpytorch.models.ExactGP):
    """Zero mean (or ``mean``, a GPyTorch mean module), GPyTorch's own
    ScaleKernel(PeriodicKernel(P) * RBFKernel(R))."""

    def __init__(self, x, y, likelihood, periodic_dims, rbf_dims, mean=None):
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ZeroMean() if mean is None else mean
        parts = []
        if periodic_dims:
            parts.append(gpytorch.kernels.PeriodicKernel(
                active_dims=tuple(periodic_dims), ard_num_dims=len(periodic_dims)))
        if rbf_dims:
            parts.append(gpytorch.kernels.RBFKernel(active_dims=tuple(rbf_dims), ard_num_dims=len(rbf_dims)))
        base = parts[0] if len(parts) == 1 else gpytorch.kernels.ProductKernel(*parts)
        self.covar_module = gpytorch.kernels.ScaleKernel(base)
        self.periodic = parts[0] if periodic_dims else None
        self.rbf = parts[-1] if rbf_dims else None

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def gpytorch_models(posterior: GPPosterior) -> list:
    """One GPyTorch ExactGP per output, in eval mode, with the posterior's hyperparameters."""
    from pipeline.gp.sparse import SparseGPPosterior

    if isinstance(posterior, SparseGPPosterior):
        raise TypeError("the GPyTorch reference rebuilds an exact GP; a sparse posterior has no exact K⁻¹")
    h = posterior.hypers
    x = posterior.inputs
    models = []
    for o in range(h.n_out):
        # Standardised targets ỹ = (y − μ)/σ: the residual r = ỹ − h̃(S) from α = K⁻¹ r, plus the
        # standardised prior mean h̃ = (h − μ)/σ.
        y = (posterior.cholesky[o] @ (posterior.cholesky[o].T @ posterior.alpha[o])).detach()
        mean = None if h.mean is None else standardised_mean(h, o, posterior.y_mean[o], posterior.y_std[o])
        if mean is not None:
            with torch.no_grad():
                y = y + mean(x)
        likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_constraint=gpytorch.constraints.GreaterThan(torch.tensor(0.0, dtype=torch.float64)))
        model = StockExactGP(x, y, likelihood, list(h.periodic_dims), list(h.rbf_dims), mean).double()
        with torch.no_grad():
            likelihood.noise = h.noise[o]
            model.covar_module.outputscale = h.outputscale[o]
            if model.periodic is not None:
                model.periodic.period_length = h.period[o][None]
                model.periodic.lengthscale = h.periodic_lengthscale[o][None]
            if model.rbf is not None:
                model.rbf.lengthscale = h.rbf_lengthscale[o][None]
        model.eval(); likelihood.eval()
        models.append(model)
    return models


class HarmonicLinearMean(gpytorch.means.LinearMean):
    """GPyTorch's LinearMean on [s, sin(ω s_P), cos(ω s_P)], ω = 2π/p per periodic input."""

    def __init__(self, d: int, periodic_dims, omega: torch.Tensor):
        super().__init__(d + 2 * len(periodic_dims))
        self.periodic_dims, self.omega = list(periodic_dims), omega

    def forward(self, x):
        a = x[..., self.periodic_dims] * self.omega
        return super().forward(torch.cat([x, torch.sin(a), torch.cos(a)], dim=-1))


def standardised_mean(h: KernelHypers, o: int, y_mean, y_std) -> HarmonicLinearMean:
    """Output o's affine mean on standardised targets, h̃ = (h − μ)/σ: weights [W, A, B]/σ,
    bias (b − μ)/σ."""
    m = h.mean
    mean = HarmonicLinearMean(m.weight.shape[1], h.periodic_dims, 2 * math.pi / h.period[o]).double()
    with torch.no_grad():
        mean.weights.copy_(torch.cat([m.weight[o], m.sin[o], m.cos[o]])[:, None] / y_std)
        mean.bias.copy_(((m.bias[o] - y_mean) / y_std).reshape(1))
    return mean


def autograd_mean_and_jacobian(models: list, posterior: GPPosterior, s: torch.Tensor):
    """m (Q, n_out) and ∂m/∂s (Q, n_out, d) by backward passes through GPyTorch predictions.

    Each query point's mean depends on its own input only, so one backward of Σ_q m_o(s_q)
    per output gives every row of ∂m_o/∂s.
    """
    s = s.detach().clone().requires_grad_(True)
    means, jacs = [], []
    for o, model in enumerate(models):
        with gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(10**6):
            m = model(s).mean * posterior.y_std[o] + posterior.y_mean[o]
        (grad,) = torch.autograd.grad(m.sum(), s)
        means.append(m.detach())
        jacs.append(grad)
    return torch.stack(means, -1), torch.stack(jacs, 1)


class GPyTorchEvaluator:
    """The evaluator interface of :class:`pipeline.gp.fast.FastMeanJacobian`, through GPyTorch."""

    def __init__(self, posterior: GPPosterior):
        self.posterior, self.models = posterior, gpytorch_models(posterior)

    def __call__(self, s):
        m, j = autograd_mean_and_jacobian(self.models, self.posterior, torch.as_tensor(s, dtype=torch.float64))
        return m.numpy(), j.numpy()

    def mean(self, s):
        return self(s)[0]
