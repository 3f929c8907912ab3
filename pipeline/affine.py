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


def continuous_from_discrete(A: np.ndarray, B: np.ndarray, C: np.ndarray, period: float):
    """A_c, B_c, C_c (batched over the leading axis) by the matrix logarithm, see module doc.

    Raises ValueError where log(A) has no real branch (A with eigenvalues on the negative axis).
    """
    n, nx = A.shape[0], A.shape[1]
    A_c = np.empty_like(A)
    B_c = np.empty_like(B)
    C_c = np.empty_like(C)
    block = np.zeros((2 * nx, 2 * nx))
    for i in range(n):
        log_a = scipy.linalg.logm(A[i])
        if np.iscomplexobj(log_a):
            if np.abs(log_a.imag).max() > 1e-8 * max(1.0, np.abs(log_a.real).max()):
                raise ValueError(f"matrix {i}: log(A) is not real (eigenvalues {np.linalg.eigvals(A[i])})")
            log_a = log_a.real
        A_c[i] = log_a / period
        block[:nx, :nx] = log_a
        block[:nx, nx:] = np.eye(nx) * period
        phi = scipy.linalg.expm(block)[:nx, nx:]
        B_c[i] = np.linalg.solve(phi, B[i])
        C_c[i] = np.linalg.solve(phi, C[i])
    return A_c, B_c, C_c
