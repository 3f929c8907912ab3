"""The GP's predictive uncertainty along a planned trajectory, propagated by the linearised model.

Along a plan x_0 … x_N, u_0 … u_{N−1} of x⁺ = F(x, u) + w, with w ~ N(0, diag σ²(x, u)) the GP's
posterior variance of each learned state's increment (independent GPs; zero for states it does
not learn), the first-order covariance of the predicted states (the propagation of zero-order
robust GP-MPC, with Σ_0 = 0: the current state is measured):

    Σ_{k+1} = A_k Σ_k A_kᵀ + diag σ²(x_k, u_k),   A_k = ∂F/∂x at (x_k, u_k),

and the band x_k ± 2 √diag Σ_k. The uncertainty-aware MPC (:class:`pipeline.mpc.controller.LTVMPC`
with ``tighten_sigmas`` c) tightens the state bounds by it, x_lo + c σ_k ≤ x_k ≤ x_hi − c σ_k
(σ_k along the step's candidate, fixed for the QP: the zero-order approximation), propagated
through the plan closed by the time-varying LQR gains K_k of its linearisation (A_k + B_k K_k in
place of A_k: the MPC re-plans at every step, so the error does not grow as it would open loop; an
unstable robot's open-loop σ_k reaches the bounds' width within a second). The feedback is an
assumption of the tightening (the errors are taken as corrected by u = ū + K_k (x − x̄)); the MPC
does not apply K_k, and the inputs are not tightened by it. The recording's ±2σ bands are the
open-loop σ_k along each plan (:func:`plan_std`), the same for every GP controller. Point estimates
throughout (hyperparameters, prior mean), as in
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


def propagated_std(A: np.ndarray, var: np.ndarray) -> np.ndarray:
    """√diag Σ_k (n, N + 1, nx) by the recursion of the module docstring from Σ_0 = 0, given the
    linearisations A_k (n, N, nx, nx) and the increment variances σ²(x_k, u_k) (n, N, nx)."""
    n, N, nx = var.shape
    cov = np.zeros((n, nx, nx))
    std = np.zeros((n, N + 1, nx))
    diag = np.arange(nx)
    for k in range(N):
        cov = A[:, k] @ cov @ np.swapaxes(A[:, k], 1, 2)
        cov[:, diag, diag] += var[:, k]
        std[:, k + 1] = np.sqrt(np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None))
    return std


def plan_std(dynamics, variance: IncrementVariance, plan_x: np.ndarray, plan_u: np.ndarray) -> np.ndarray:
    """√diag Σ_k (n, N + 1, nx) along each of n plans x (n, N + 1, nx), u (n, N, nu), by the
    recursion of the module docstring (``dynamics.affine`` gives A_k; one batched call each)."""
    n, m, nx = plan_x.shape
    N = plan_u.shape[1]
    if m != N + 1:
        raise ValueError(f"plan of {m} states for {N} inputs (want N + 1 = {N + 1})")
    xs, us = plan_x[:, :N].reshape(-1, nx), plan_u.reshape(n * N, -1)
    A = dynamics.affine(xs, us)[0].reshape(n, N, nx, nx)
    return propagated_std(A, variance(xs, us).reshape(n, N, nx))


def lqr_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, Q_f: np.ndarray) -> np.ndarray:
    """The time-varying LQR gains K_k (N, nu, nx) of x_{k+1} = A_k x_k + B_k u_k, u_k = K_k x_k,
    for Σ xᵀQx + uᵀRu + x_NᵀQ_f x_N, by the backward Riccati recursion: P_N = Q_f,
    K_k = −(R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k,  P_k = Q + A_kᵀ P_{k+1} (A_k + B_k K_k)."""
    N, nx, nu = B.shape
    K = np.empty((N, nu, nx))
    P = np.array(Q_f, dtype=np.float64)
    for k in range(N - 1, -1, -1):
        PB = P @ B[k]
        S, rhs = R + B[k].T @ PB, PB.T @ A[k]
        try:
            K[k] = -np.linalg.solve(S, rhs)
        except np.linalg.LinAlgError:  # R ⪰ 0 singular where B_kᵀ P B_k is too: the least-norm gain
            K[k] = -np.linalg.lstsq(S, rhs, rcond=None)[0]
        P = Q + A[k].T @ P @ (A[k] + B[k] @ K[k])
        P = 0.5 * (P + P.T)
    return K


def tightened_bounds(lo: np.ndarray, hi: np.ndarray, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box [lo + m, hi − m] (infinite sides stay infinite); where the margins cross, both
    sides meet at the box's centre (the bound as tight as it can be, never empty)."""
    lo_t, hi_t = lo + margin, hi - margin
    crossed = lo_t > hi_t
    if crossed.any():  # both sides finite there
        centre = 0.5 * (np.where(crossed, lo, 0.0) + np.where(crossed, hi, 0.0))
        lo_t, hi_t = np.where(crossed, centre, lo_t), np.where(crossed, centre, hi_t)
    return lo_t, hi_t
