"""Exact GP posterior mean and its Jacobian, rebuilt from training data and hyperparameters.

For output o with prior mean h_o(s) (the constant μ_o, or the affine mean of
:class:`pipeline.gp.kernel.AffineMeanHypers`, raw units) and standardised residuals
r_o = (y_o − h_o(S))/σ_o:

.. math::

    α_o = (K_o + σ_{n,o}^2 I)^{-1} r_o, \\qquad
    m_o(s) = h_o(s) + σ_o \\, k_o(s, S) α_o, \\qquad
    ∂m_o/∂s = ∂h_o/∂s + σ_o \\sum_j α_{oj} \\, ∂k_o(s, s_j)/∂s

with ∂h_o/∂s = 0 for the constant mean. The affine mean enters as fixed weights (the fit's
posterior mean β̄), so the predictive variance is the kernel's alone, GPyTorch's for a fixed
``LinearMean``: it leaves out the weights' own uncertainty (the extra term of R&W eq. 2.42).
α comes from a float64 Cholesky factor; no pass through GPyTorch's prediction code.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.gp.kernel import (KernelHypers, affine_mean, affine_mean_grad, blocked_kernel_matrix, kernel_and_grad,
                                kernel_matrix)


class GPPosterior:
    """Posterior of ``n_out`` independent GPs sharing the inputs S (M, d)."""

    def __init__(self, inputs: np.ndarray, targets: np.ndarray, hypers: KernelHypers,
                 y_mean: np.ndarray, y_std: np.ndarray):
        # Private C-ordered copies: the products below (and so the last bits of α) follow the layout.
        self.inputs = torch.as_tensor(np.array(inputs, dtype=np.float64, order="C"))
        self.hypers = hypers
        self.y_mean = torch.as_tensor(np.asarray(y_mean, dtype=np.float64))
        self.y_std = torch.as_tensor(np.asarray(y_std, dtype=np.float64))
        targets = torch.as_tensor(np.array(targets, dtype=np.float64, order="C"))
        ystd = (targets - self.prior_mean(self.inputs)) / self.y_std
        K = blocked_kernel_matrix(hypers, self.inputs, self.inputs)  # a new tensor: σ_n² added in place
        K.diagonal(dim1=-2, dim2=-1).add_(hypers.noise[:, None])  # (the same numbers as K + σ_n² I)
        self.cholesky = torch.linalg.cholesky(K)  # (n_out, M, M)
        self.alpha = torch.cholesky_solve(ystd.T[..., None], self.cholesky)[..., 0]  # (n_out, M)

    @property
    def n_out(self) -> int:
        return self.hypers.n_out

    def prior_mean(self, s: torch.Tensor) -> torch.Tensor:
        """h(s) in raw units: μ (n_out,), broadcasting, or the affine mean (Q, n_out)."""
        return self.y_mean if self.hypers.mean is None else affine_mean(self.hypers, s)

    def mean_torch(self, s: torch.Tensor) -> torch.Tensor:
        """m(s) for s (Q, d) as a differentiable torch expression: (Q, n_out)."""
        k = kernel_matrix(self.hypers, s, self.inputs)
        return self.prior_mean(s) + self.y_std * torch.einsum("oqm,om->qo", k, self.alpha)

    def mean(self, s: np.ndarray) -> np.ndarray:
        """m(s) for s (Q, d): (Q, n_out)."""
        with torch.no_grad():
            return self.mean_torch(torch.as_tensor(np.asarray(s, dtype=np.float64))).numpy()

    def mean_and_jacobian(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """m(s) (Q, n_out) and ∂m/∂s (Q, n_out, d) in closed form."""
        st = torch.as_tensor(np.asarray(s, dtype=np.float64))
        with torch.no_grad():
            k, grad = kernel_and_grad(self.hypers, st, self.inputs)
            m = self.prior_mean(st) + self.y_std * torch.einsum("oqm,om->qo", k, self.alpha)
            jac = self.y_std[None, :, None] * torch.einsum("oqmd,om->qod", grad, self.alpha)
            if self.hypers.mean is not None:
                jac = jac + affine_mean_grad(self.hypers, st)
        return m.numpy(), jac.numpy()

    def variance(self, s: np.ndarray) -> np.ndarray:
        """Posterior variance of the latent function, raw units: (Q, n_out)."""
        st = torch.as_tensor(np.asarray(s, dtype=np.float64))
        with torch.no_grad():
            k = kernel_matrix(self.hypers, st, self.inputs)  # (o, Q, M)
            v = torch.linalg.solve_triangular(self.cholesky, k.transpose(1, 2), upper=False)
            var = self.hypers.outputscale[:, None] - (v**2).sum(1)
        return (var.clamp_min(0.0) * self.y_std[:, None] ** 2).T.numpy()
