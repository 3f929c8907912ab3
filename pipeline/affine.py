"""Discrete and continuous affine models from a one-step map's value and Jacobian.

Discrete, at (x̄, ū), for x⁺ = x + h(x, u):

    A = I + ∂h/∂x,   B = ∂h/∂u,   C = h(x̄, ū) + x̄ − A x̄ − B ū.

Continuous, the affine ODE ẋ = A_c x + B_c u + C_c whose exact sample-and-hold flow over T
is that discrete model:

    A_c = log(A) / T,   Φ = ∫₀ᵀ e^{A_c τ} dτ,   B_c = Φ⁻¹ B,   C_c = Φ⁻¹ C.

Where ∂h/∂x = A − I is invertible, Φ = A_c⁻¹(A − I), so Φ⁻¹ = (A − I)⁻¹ A_c: the paper's
"A⁻¹ A_c" with A read as ∂h/∂x.  Φ is computed from the block exponential
exp([[A_c, I], [0, 0]] T) = [[A, Φ], [0, I]], which stays defined where A_c is singular.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def discrete_affine(x: np.ndarray, u: np.ndarray, h: np.ndarray, jac_x: np.ndarray, jac_u: np.ndarray):
    """A (n, nx, nx), B (n, nx, nu), C (n, nx) from h (n, nx) and its Jacobians at (x̄, ū)."""
    nx = x.shape[-1]
    A = np.eye(nx)[None] + jac_x
    B = jac_u
    C = h + x - (A @ x[..., None])[..., 0] - (B @ u[..., None])[..., 0]
    return A, B, C


EIG_COND_MAX = 1e4  # eigenvector condition number up to which the batched eigen path is used


def continuous_from_discrete(A: np.ndarray, B: np.ndarray, C: np.ndarray, period: float):
    """A_c, B_c, C_c (batched over the leading axis) by the matrix logarithm, see module doc.

    Batched by eigendecomposition where A = V Λ V⁻¹ is well conditioned (cond V ≤ EIG_COND_MAX):
    log A = V log Λ V⁻¹ and Φ = V diag(T (λ − 1) / log λ) V⁻¹ (T where λ = 1), the principal
    branch; elsewhere (defective or nearly defective A, e.g. a double integrator) one matrix at
    a time by ``scipy.linalg.logm`` and the block exponential.

    Raises ValueError where log(A) has no real branch (A with eigenvalues on the negative axis).
    """
    A_c, B_c, C_c = np.empty_like(A), np.empty_like(B), np.empty_like(C)
    done = _by_eigendecomposition(A, B, C, period, A_c, B_c, C_c)
    for i in np.flatnonzero(~done):
        A_c[i], B_c[i], C_c[i] = _one_by_logm(A[i], B[i], C[i], period, i)
    return A_c, B_c, C_c


def _by_eigendecomposition(A, B, C, period, A_c, B_c, C_c) -> np.ndarray:
    """Fill the rows whose A diagonalises well and has a real logarithm; return which rows."""
    lam, V = np.linalg.eig(A)
    negative = np.any((lam.real <= 0) & (np.abs(lam.imag) <= 1e-12 * np.abs(lam)), axis=1)
    ok = ~negative & (np.linalg.cond(V) <= EIG_COND_MAX)
    if not ok.any():
        return ok
    lam, V = lam[ok], V[ok]
    V_inv = np.linalg.inv(V)
    log_lam = np.log(lam.astype(np.complex128))
    tiny = np.abs(log_lam) < 1e-6
    safe = np.where(tiny, 1.0, log_lam)
    g = np.where(tiny, period * (1.0 + log_lam / 2 + log_lam ** 2 / 6), period * (lam - 1.0) / safe)
    log_a = (V * log_lam[:, None, :]) @ V_inv
    phi_inv = (V * (1.0 / g)[:, None, :]) @ V_inv
    scale = np.maximum(1.0, np.abs(log_a.real).max(axis=(1, 2)))
    real = np.abs(log_a.imag).max(axis=(1, 2)) <= 1e-8 * scale
    rows = np.flatnonzero(ok)[real]
    A_c[rows] = log_a[real].real / period
    B_c[rows] = (phi_inv[real] @ B[rows]).real
    C_c[rows] = (phi_inv[real] @ C[rows][..., None])[..., 0].real
    ok[np.flatnonzero(ok)[~real]] = False
    return ok


def _one_by_logm(A, B, C, period, i):
    """One matrix: A_c = logm(A)/T, Φ from exp([[log A, T I], [0, 0]]) (defined where A_c is singular)."""
    nx = A.shape[0]
    log_a = scipy.linalg.logm(A)
    if np.iscomplexobj(log_a):
        if np.abs(log_a.imag).max() > 1e-8 * max(1.0, np.abs(log_a.real).max()):
            raise ValueError(f"matrix {i}: log(A) is not real (eigenvalues {np.linalg.eigvals(A)})")
        log_a = log_a.real
    block = np.zeros((2 * nx, 2 * nx))
    block[:nx, :nx] = log_a
    block[:nx, nx:] = np.eye(nx) * period
    phi = scipy.linalg.expm(block)[:nx, nx:]
    return log_a / period, np.linalg.solve(phi, B), np.linalg.solve(phi, C)
