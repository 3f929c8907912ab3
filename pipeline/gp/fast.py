"""The posterior mean and its Jacobian as two batched matrix products (numpy, no torch).

With a_i = 2π s_i / p_i on periodic inputs and z_j = s_j / ℓ_j on RBF inputs, for one output

.. math::

    \\log \\frac{k(s, s')}{σ²} = − \\sum_i \\frac{1 − \\cos a_i \\cos a'_i − \\sin a_i \\sin a'_i}{λ_i}
                    − \\tfrac12 ‖z‖² − \\tfrac12 ‖z'‖² + z·z' = φ(s) · ψ(s')

with query features φ = [cos a, sin a, z, −½‖z‖², 1] and training features
ψ = [cos a' / λ, sin a' / λ, z', 1, − Σ 1/λ − ½‖z'‖²], so K(s, S) = σ² exp(Φ Ψᵀ): one product.
With w_m = α_m k(s, s_m), a second product exp(Φ Ψᵀ) [σ²α cos a', σ²α sin a', σ²α z', σ²α] gives every sum
the mean and the Jacobian need:

.. math::

    m = Σ_m w_m,  \\quad
    ∂m/∂s_i = −σ_y \\frac{2π}{p_i λ_i} \\big(\\sin a_i \\, (w · \\cos a'_i) − \\cos a_i \\, (w · \\sin a'_i)\\big),
    \\quad ∂m/∂s_j = −σ_y \\big(z_j (w · 1) − w · z'_j\\big) / ℓ_j

With the constant prior mean m = μ_y + σ_y Σ_m w_m; the affine one
(:class:`pipeline.gp.kernel.AffineMeanHypers`) puts h(s) = W s + A·sin a + B·cos a + b in place
of μ_y and adds W + ω (A cos a − B sin a) to ∂m/∂s, from the query's cos a and sin a above.
Everything is cached from a :class:`pipeline.gp.posterior.GPPosterior` once; a call costs
two batched BLAS products of O(n_out · Q · M · d) and one exponential of n_out · Q · M numbers.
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
        self._P, self._R = as_index(self.P), as_index(self.R)
        S = posterior.inputs.numpy()
        self.d = S.shape[1]
        alpha = posterior.alpha.numpy()  # (o, M)
        n_out, M = alpha.shape
        self.y_mean, self.y_std = posterior.y_mean.numpy(), posterior.y_std.numpy()
        self.omega = 2 * math.pi / h.period.numpy()  # (o, |P|)
        per_scale = 1.0 / h.periodic_lengthscale.numpy()  # 1/λ (o, |P|)
        self.inv_ls = 1.0 / h.rbf_lengthscale.numpy()  # (o, |R|)
        nP, nR = len(self.P), len(self.R)
        a = S[None, :, self._P] * self.omega[:, None, :]  # (o, M, |P|)
        z = S[None, :, self._R] * self.inv_ls[:, None, :]  # (o, M, |R|)
        const = -per_scale.sum(-1)[:, None] - 0.5 * (z**2).sum(-1)  # (o, M)
        scale = per_scale[:, None, :]
        # ψᵀ, (o, F, M) with F = 2|P| + |R| + 2, for the exponent product Φ Ψᵀ.
        self._psi_T = np.concatenate([np.cos(a) * scale, np.sin(a) * scale, z, np.ones((n_out, M, 1)),
                                      const[..., None]], axis=-1).transpose(0, 2, 1).copy()
        # σ²α-weighted training features (o, M, 2|P| + |R| + 1): K/σ² times this gives every sum.
        # (σ² scales α rather than entering the exponent: exp(log σ² + …) would round ~10x worse.)
        alpha = alpha * h.outputscale.numpy()[:, None]
        self._alpha_feats = np.ascontiguousarray(
            alpha[..., None] * np.concatenate([np.cos(a), np.sin(a), z, np.ones((n_out, M, 1))], axis=-1))
        self._slices = (slice(0, nP), slice(nP, 2 * nP), slice(2 * nP, 2 * nP + nR))
        self._n_feat = 2 * nP + nR + 2
        # Jacobian factors with σ_y folded in: −σ_y 2π/(p λ) and σ_y/ℓ, (o, 1, |·|).
        self._jac_P = -(self.omega * per_scale * self.y_std[:, None])[:, None, :]
        self._jac_R = (self.inv_ls * self.y_std[:, None])[:, None, :]
        # affine prior mean, raw units: W (o, d), A, B (o, 1, |P|), b (o,); None: the constant μ_y
        self._affine = h.mean is not None
        if self._affine:
            self._W, self._b = h.mean.weight.numpy(), h.mean.bias.numpy()
            self._A, self._B = h.mean.sin.numpy()[:, None, :], h.mean.cos.numpy()[:, None, :]

    def _prior(self, s: np.ndarray, cos_q: np.ndarray, sin_q: np.ndarray) -> np.ndarray:
        """h(s): μ_y (o,), broadcasting, or W s + A·sin a + B·cos a + b (Q, o)."""
        if not self._affine:
            return self.y_mean
        return s @ self._W.T + self._b + (self._A * sin_q + self._B * cos_q).sum(-1).T

    def _sums(self, s: np.ndarray):
        """K α-weighted sums (o, Q, 2|P| + |R| + 1) and the query's cos a, sin a, z (views of Φ)."""
        n_out, Q = self.y_std.shape[0], s.shape[0]
        sc, ss, sz = self._slices
        phi = np.empty((n_out, Q, self._n_feat))
        a = s[None, :, self._P] * self.omega[:, None, :]  # (o, Q, |P|)
        np.cos(a, out=phi[..., sc])
        np.sin(a, out=phi[..., ss])
        z_q = phi[..., sz]
        np.multiply(s[None, :, self._R], self.inv_ls[:, None, :], out=z_q)
        phi[..., -2] = -0.5 * (z_q * z_q).sum(-1)
        phi[..., -1] = 1.0
        k = np.matmul(phi, self._psi_T)  # log K/σ² (o, Q, M)
        np.exp(k, out=k)
        return np.matmul(k, self._alpha_feats), phi[..., sc], phi[..., ss], z_q

    def mean(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(s, dtype=np.float64))
        sums, cos_q, sin_q, _ = self._sums(s)
        # The same products as __call__: predictions and affine models agree to the last bit.
        return self._prior(s, cos_q, sin_q) + self.y_std * sums[..., -1].T

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_2d(np.asarray(s, dtype=np.float64))
        sums, cos_q, sin_q, z_q = self._sums(s)
        sc, ss, sz = self._slices
        w_sum = sums[..., -1]  # (o, Q)
        mean = self._prior(s, cos_q, sin_q) + self.y_std * w_sum.T
        jac = np.empty((self.y_std.shape[0], s.shape[0], self.d))
        if self.P:
            jac[:, :, self._P] = self._jac_P * (sin_q * sums[..., sc] - cos_q * sums[..., ss])
        if self.R:
            jac[:, :, self._R] = self._jac_R * (sums[..., sz] - z_q * w_sum[..., None])
        if self._affine:
            jac += self._W[:, None, :]
            if self.P:
                jac[:, :, self._P] += self.omega[:, None, :] * (self._A * cos_q - self._B * sin_q)
        return mean, jac.transpose(1, 0, 2)


def as_index(dims: list[int]) -> slice | list[int]:
    """``dims`` as a slice where they are consecutive (basic indexing is cheaper than a list)."""
    if dims and dims == list(range(dims[0], dims[-1] + 1)):
        return slice(dims[0], dims[-1] + 1)
    return dims
