"""The posterior mean and its Jacobian as a few batched matrix products (numpy, no torch).

With a_i = 2π s_i / p_i on periodic inputs and z_j = s_j / ℓ_j on RBF inputs, for one output

.. math::

    \\sin^2(π Δ_i / p_i) = \\tfrac12 (1 − \\cos a_i \\cos a'_i − \\sin a_i \\sin a'_i),
    \\qquad ‖z − z'‖² = ‖z‖² + ‖z'‖² − 2 z·z'

so K(s, S) comes from products with cached training features.  With w_m = α_m k(s, s_m):

.. math::

    ∂m/∂s_i = −σ_y \\frac{2π}{p_i λ_i} \\big(\\sin a_i \\, (w · \\cos a'_i) − \\cos a_i \\, (w · \\sin a'_i)\\big),
    \\qquad ∂m/∂s_j = −σ_y \\big(z_j (w · 1) − w · z'_j\\big) / ℓ_j

Everything is cached from a :class:`pipeline.gp.posterior.GPPosterior` once; a call costs
O(n_out · Q · M · d) in BLAS, batched over the Q query points (the horizon).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.gp.posterior import GPPosterior


class FastMeanJacobian:
    """Cached features of a posterior; :meth:`__call__` gives m (Q, n_out) and ∂m/∂s (Q, n_out, d)."""

    def __init__(self, posterior: GPPosterior):
        h = posterior.hypers
        self.P, self.R = list(h.periodic_dims), list(h.rbf_dims)
        S = posterior.inputs.numpy()
        self.d = S.shape[1]
        self.alpha = posterior.alpha.numpy()  # (o, M)
        self.outputscale = h.outputscale.numpy()  # (o,)
        self.y_mean, self.y_std = posterior.y_mean.numpy(), posterior.y_std.numpy()
        self.omega = 2 * math.pi / h.period.numpy()  # (o, |P|)
        self.per_scale = 1.0 / h.periodic_lengthscale.numpy()  # 1/λ (o, |P|)
        self.inv_ls = 1.0 / h.rbf_lengthscale.numpy()  # (o, |R|)
        a = S[None, :, self.P] * self.omega[:, None, :]  # (o, M, |P|)
        self.cos_t, self.sin_t = np.cos(a), np.sin(a)
        self.z_t = S[None, :, self.R] * self.inv_ls[:, None, :]  # (o, M, |R|)
        self.z_t_sq = (self.z_t**2).sum(-1)  # (o, M)
        # Transposed copies for the batched products: (o, |·|, M).
        self.cos_tT, self.sin_tT = self.cos_t.transpose(0, 2, 1).copy(), self.sin_t.transpose(0, 2, 1).copy()
        self.z_tT = self.z_t.transpose(0, 2, 1).copy()

    def _kernel(self, s: np.ndarray):
        a = s[None, :, self.P] * self.omega[:, None, :]  # (o, Q, |P|)
        cos_q, sin_q = np.cos(a), np.sin(a)
        z_q = s[None, :, self.R] * self.inv_ls[:, None, :]  # (o, Q, |R|)
        # −2 Σ_i sin²(πΔ_i/p_i)/λ_i = −Σ_i (1 − cos cos' − sin sin')/λ_i
        scale = self.per_scale[:, None, :]
        per = (cos_q * scale) @ self.cos_tT + (sin_q * scale) @ self.sin_tT - self.per_scale.sum(-1)[:, None, None]
        sq = (z_q**2).sum(-1)[:, :, None] + self.z_t_sq[:, None, :] - 2 * (z_q @ self.z_tT)
        k = self.outputscale[:, None, None] * np.exp(per - 0.5 * np.maximum(sq, 0.0))
        return k, cos_q, sin_q, z_q

    def mean(self, s: np.ndarray) -> np.ndarray:
        k, *_ = self._kernel(np.atleast_2d(np.asarray(s, dtype=np.float64)))
        # The same summation as __call__: predictions and affine models agree to the last bit.
        return self.y_mean + self.y_std * (k * self.alpha[:, None, :]).sum(-1).T

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_2d(np.asarray(s, dtype=np.float64))
        k, cos_q, sin_q, z_q = self._kernel(s)
        w = k * self.alpha[:, None, :]  # (o, Q, M)
        w_sum = w.sum(-1)  # (o, Q)
        mean = self.y_mean + self.y_std * w_sum.T
        jac = np.empty((self.y_std.shape[0], s.shape[0], self.d))
        if self.P:
            coef = (self.omega * self.per_scale)[:, None, :]  # 2π/(p λ)
            jac[:, :, self.P] = -coef * (sin_q * (w @ self.cos_t) - cos_q * (w @ self.sin_t))
        if self.R:
            jac[:, :, self.R] = -(z_q * w_sum[..., None] - w @ self.z_t) * self.inv_ls[:, None, :]
        jac *= self.y_std[:, None, None]
        return mean, jac.transpose(1, 0, 2)
