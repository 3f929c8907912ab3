"""The sparse GP's negative collapsed bound per point and its gradient in closed form (numpy, LAPACK).

What the bound fit of :mod:`pipeline.gp.sparse` evaluates sixty times per output: the function of
:func:`pipeline.gp.sparse.neg_bound_per_point` (its module docstring), with the gradient written
out instead of taken by autograd through the triangular solve and A Aᵀ. The O(N m²) work is three
products per evaluation (the solve A = L⁻¹P/σ, the syrk A Aᵀ, and one GEMM with one more solve for
∂f/∂P) against autograd's five; everything else is m × m.

With K_ZZ = U = L Lᵀ (its jitter ε fixed), P = K_ZX, A = L⁻¹P/σ_n, B = I + A Aᵀ = L_B L_Bᵀ,
a = A r, g = B⁻¹ a, the doubled bound

.. math::

    f = 2N · (−F/N) = \\frac{‖r‖² − aᵀg}{σ_n²} + \\log|B| + N \\log σ_n² + N \\log 2π + \\frac{Nσ_f²}{σ_n²} − ‖A‖_F²

and, by reverse mode through A = L⁻¹P/σ written out (M = ggᵀ/σ² + B⁻¹ − I):

.. math::

    \\frac{∂f}{∂A} = 2 M A − \\frac{2 g rᵀ}{σ²}, \\quad
    \\frac{∂f}{∂P} = \\frac{L^{-T}}{σ} \\frac{∂f}{∂A} \\ \\text{(a triangular solve)}, \\quad
    \\frac{∂f}{∂L} = −\\operatorname{tril}\\Big(L^{-T} \\frac{∂f}{∂A} Aᵀ\\Big), \\quad
    \\frac{∂f}{∂A} Aᵀ = 2 M (B − I) − \\frac{2 g aᵀ}{σ²} \\ (m × m),

then ∂f/∂U from ∂f/∂L by the Cholesky factor's backward pass (:func:`_cholesky_backward`, by
solves), and, with P and U held,

.. math::

    \\frac{∂f}{∂σ²} = \\frac{2aᵀg − ‖r‖² − gᵀ(B − I)g − Nσ_f²}{σ⁴} + \\frac{N − m + \\operatorname{tr} B^{-1} + ‖A‖_F²}{σ²}

(σ² = σ_n²). With P = σ_f² exp(C F_ZX) and U − εI = σ_f² exp(C F_ZZ) (rates C = [1/λ, 1/ℓ²],
:func:`pipeline.gp.kernel.pair_features`): ∂f/∂C = F_ZX (∂f/∂P ∘ P) + F_ZZ (∂f/∂U ∘ (U − εI)),
∂f/∂σ_f² = (Σ ∂f/∂P ∘ P + Σ ∂f/∂U ∘ (U − εI))/σ_f² + N/σ², then to the raw θ as
:class:`pipeline.gp.mll_numpy.NegMLL` does. Tested against autograd through the torch form.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import blas, lapack

from pipeline.gp.mll_numpy import ConstraintMap


class NegBound:
    """−F/N and its gradient in the raw θ = [outputscale, noise, periodic λ, RBF ℓ] for one output:
    pair features F_ZZ = ``pair_features(Z, Z)`` (|P| + |R|, m²) and F_XZ = ``pair_features(X, Z)``
    (|P| + |R|, N m: K_ZX comes out column-major, as LAPACK takes it), standardised targets r (N,),
    K_ZZ's jitter, and the fit's constraints (:func:`pipeline.gp.fit_batched.fit_constraints`).
    A factor that fails raises ``factor_error`` (the fit's stop, as the torch form's)."""

    def __init__(self, features_zz: np.ndarray, features_xz: np.ndarray, r: np.ndarray, jitter: float,
                 constraints: dict, n_periodic: int, factor_error: type[Exception]):
        self.f_zz, self.f_xz = np.ascontiguousarray(features_zz), np.ascontiguousarray(features_xz)
        self.r = np.ascontiguousarray(r, dtype=np.float64)
        self.N = self.r.shape[0]
        self.m = math.isqrt(self.f_zz.shape[1])
        self.jitter, self.nP, self.factor_error = float(jitter), n_periodic, factor_error
        c = constraints
        self.maps = [ConstraintMap(c["outputscale"]), ConstraintMap(c["noise"]), ConstraintMap(c["periodic"]),
                     ConstraintMap(c["rbf"])]
        self.rr = float(self.r @ self.r)

    def values(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The constrained values [σ_f², σ_n², λ, ℓ] of θ and dv/dθ."""
        nP = self.nP
        parts = [mp(theta[sl]) for mp, sl in zip(self.maps, (slice(0, 1), slice(1, 2), slice(2, 2 + nP),
                                                                 slice(2 + nP, None)))]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def _cholesky(self, K: np.ndarray, what: str) -> np.ndarray:
        L, info = lapack.dpotrf(K, lower=1, clean=1)
        if info != 0:
            raise self.factor_error(f"{what} is not positive definite (LAPACK dpotrf info {info})")
        return L

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """(−F/N, ∂(−F/N)/∂θ)."""
        with np.errstate(all="ignore"):  # a line search far out: non-finite, the fit's NotFinite
            return self._evaluate(np.asarray(theta, dtype=np.float64))

    def _evaluate(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        m, N, nP, r = self.m, self.N, self.nP, self.r
        v, dv = self.values(theta)
        sf, sn, lam, ell = v[0], v[1], v[2:2 + nP], v[2 + nP:]
        sigma = math.sqrt(sn)
        rates = np.concatenate([1.0 / lam, 1.0 / ell ** 2])
        Kzz = np.exp(rates @ self.f_zz).reshape(m, m)
        Kzz *= sf  # U − εI
        U = Kzz.copy()
        U.flat[::m + 1] += self.jitter
        L = self._cholesky(U, "K_ZZ with its jitter")
        P_T = np.exp(rates @ self.f_xz).reshape(N, m)
        P_T *= sf
        P = P_T.T  # K_ZX (m, N), column-major
        A, info = lapack.dtrtrs(L, P, lower=1)  # a column-major copy
        if info != 0:
            raise self.factor_error(f"K_ZZ's factor is singular (LAPACK dtrtrs info {info})")
        A /= sigma
        # B = I + A Aᵀ by dsyrk (the lower triangle; A column-major); ‖A‖_F² = tr A Aᵀ
        B = blas.dsyrk(1.0, A, lower=1)
        A_sq = float(np.trace(B))
        B = np.tril(B) + np.tril(B, -1).T
        B.flat[::m + 1] += 1.0
        LB = self._cholesky(B, "I + A Aᵀ")
        a = A @ r
        g, _ = lapack.dpotrs(LB, a, lower=1)  # B⁻¹ a
        ag = float(a @ g)
        f = ((self.rr - ag) / sn + 2.0 * float(np.log(np.diagonal(LB)).sum()) + N * math.log(sn)
             + N * math.log(2 * math.pi) + N * sf / sn - A_sq)
        B_inv, _ = lapack.dpotri(LB, lower=1)
        B_inv = np.tril(B_inv) + np.tril(B_inv, -1).T
        half_M = np.outer(g, g) / sn + B_inv
        half_M.flat[::m + 1] -= 1.0  # ggᵀ/σ² + B⁻¹ − I
        # ∂f/∂A = 2 (ggᵀ/σ² + B⁻¹ − I) A − 2 g rᵀ/σ², and ∂f/∂P = L⁻ᵀ ∂f/∂A / σ (a solve, no inverse)
        A_bar_T = A.T @ half_M.T  # (∂f/∂A)ᵀ, row-major (N, m): ∂f/∂A column-major
        A_bar_T *= 2.0
        A_bar_T -= np.outer(r, (2.0 / sn) * g)
        dP, _ = lapack.dtrtrs(L, A_bar_T.T, lower=1, trans=1, overwrite_b=1)
        dP /= sigma
        dP *= P  # ∂f/∂P ∘ P, column-major
        # ∂f/∂L = −tril(L⁻ᵀ ∂f/∂A Aᵀ), ∂f/∂A Aᵀ = 2 half_M (B − I) − 2 g aᵀ/σ² (m × m: no N-sized product)
        B_minus_I = B.copy()
        B_minus_I.flat[::m + 1] -= 1.0
        inner = 2.0 * (half_M @ B_minus_I) - np.outer((2.0 / sn) * g, a)
        L_bar, _ = lapack.dtrtrs(L, inner, lower=1, trans=1)
        L_bar = -np.tril(L_bar)
        dU = _cholesky_backward(L, L_bar)
        dU *= Kzz  # ∂f/∂U ∘ (U − εI)
        d_rates = self.f_xz @ dP.T.reshape(-1) + self.f_zz @ dU.reshape(-1)
        d_sf = (float(dP.sum()) + float(dU.sum())) / sf + N / sn
        d_sn = ((2.0 * ag - self.rr - float(g @ (B @ g - g)) - N * sf) / sn ** 2
                + (N - m + float(np.trace(B_inv)) + A_sq) / sn)
        scale = 0.5 / N
        d_values = scale * np.concatenate([[d_sf, d_sn], -d_rates[:nP] / lam ** 2, -2.0 * d_rates[nP:] / ell ** 3])
        grad = d_values * dv
        loss = scale * f
        if not (math.isfinite(loss) and np.isfinite(grad).all()):
            return math.inf, np.full(theta.shape, np.nan)
        return loss, grad


def _cholesky_backward(L: np.ndarray, L_bar: np.ndarray) -> np.ndarray:
    """∂f/∂U (symmetric) of U = L Lᵀ from ∂f/∂L (lower): ½(G + Gᵀ), G = L⁻ᵀ Φ(Lᵀ L̄) L⁻¹ with Φ the
    lower triangle, diagonal halved (Murray 2016, eq. 10); by triangular solves, no inverse."""
    Phi = np.tril(L.T @ L_bar)
    Phi.flat[::L.shape[0] + 1] *= 0.5
    Z, _ = lapack.dtrtrs(L, Phi, lower=1, trans=1)  # L⁻ᵀ Φ
    G_T, _ = lapack.dtrtrs(L, np.ascontiguousarray(Z.T), lower=1, trans=1)  # (Z L⁻¹)ᵀ = L⁻ᵀ Zᵀ
    return 0.5 * (G_T + G_T.T)
