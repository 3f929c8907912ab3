"""The GP's predictive uncertainty along a planned trajectory, propagated by the linearised model.

Along a plan x_0 … x_N, u_0 … u_{N−1} of x⁺ = F(x, u) + w, with w ~ N(0, diag σ²(x, u)) the GP's
posterior variance of each learned state's increment (independent GPs; zero for states it does
not learn), the first-order covariance of the predicted states (the propagation of zero-order
robust GP-MPC, with Σ_0 = 0: the current state is measured):

    Σ_{k+1} = A_k Σ_k A_kᵀ + diag σ²(x_k, u_k),   A_k = ∂F/∂x at (x_k, u_k),

and the band x_k ± 2 √diag Σ_k. Point estimates throughout (hyperparameters, prior mean), as in
:meth:`pipeline.api.LearnedModel.variance`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pipeline.records import GPModel

IncrementVariance = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (x (Q, nx), u (Q, nu)) -> (Q, nx)


def increment_variance(record: GPModel) -> IncrementVariance:
    """σ²(x, u) (Q, nx) of a fitted GP record: its posterior variance of each learned increment
    (raw units², the latent function's: no observation noise) at s = [x; u][input_index],
    scattered into the learned states' columns (zero elsewhere)."""
    posterior = record.posterior()
    layout = record.layout()
    inputs, outputs, nx = layout["input_index"], layout["output_index"], layout["nx"]

    def variance(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        s = np.concatenate([np.atleast_2d(x), np.atleast_2d(u)], axis=1)[:, inputs]
        out = np.zeros((s.shape[0], nx))
        out[:, outputs] = posterior.variance(s)
        return out

    return variance


def plan_std(dynamics, variance: IncrementVariance, plan_x: np.ndarray, plan_u: np.ndarray) -> np.ndarray:
    """√diag Σ_k (n, N + 1, nx) along each of n plans x (n, N + 1, nx), u (n, N, nu), by the
    recursion of the module docstring (``dynamics.affine`` gives A_k; one batched call each)."""
    n, m, nx = plan_x.shape
    N = plan_u.shape[1]
    if m != N + 1:
        raise ValueError(f"plan of {m} states for {N} inputs (want N + 1 = {N + 1})")
    xs, us = plan_x[:, :N].reshape(-1, nx), plan_u.reshape(n * N, -1)
    A = dynamics.affine(xs, us)[0].reshape(n, N, nx, nx)
    var = variance(xs, us).reshape(n, N, nx)
    cov = np.zeros((n, nx, nx))
    std = np.zeros((n, m, nx))
    for k in range(N):
        cov = A[:, k] @ cov @ np.swapaxes(A[:, k], 1, 2)
        cov[:, np.arange(nx), np.arange(nx)] += var[:, k]
        std[:, k + 1] = np.sqrt(np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None))
    return std
