"""Training rows chosen by a GP's posterior variance instead of by clustering (``cluster: variance``).

Given the collected transitions and a pilot GP's kernel (one per output, hyperparameters on
standardised targets), rows are taken greedily:

1. the first: the row nearest the mean of the standardised rows [x, u, x_next − x] (the row the
   agglomerative clustering keeps with one cluster);
2. each next: the row, not yet chosen, with the largest relative posterior variance

   .. math::  v(s) = \\sum_o σ_o^2(s \\mid S) / σ_{f,o}^2, \\qquad
              σ_o^2(s \\mid S) = k_o(s, s) − k_o(s, S)(K_o(S, S) + σ_{n,o}^2 I)^{-1} k_o(S, s)

   (output o's kernel conditioned on the rows S chosen so far, with its noise: n_out far from
   them, about n_out σ_n²/(σ_f² + σ_n²) at a chosen row);

until K rows (ties: the earliest row). The conditioning is an incremental Cholesky factor per
output, W = L⁻¹ K(S, ·) (|S| × n): adding row p appends w = (k(p, ·) − W_pᵀ W)/d with
d² = k(p, p) + σ_n² − ‖W_p‖², and σ²(·) drops by w²; O(n_out K² n) in all, no n × n matrix.

It is the greedy maximum-entropy (maximum-variance) design over the collected rows: it spreads the
rows through the kernel's own metric, where clustering spreads them through the standardised
coordinates and weighs the dense regions (the near-equilibrium driving) as the data do.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.clustering import standardised
from pipeline.gp.kernel import KernelHypers, kernel_matrix


def central_row(z: np.ndarray) -> int:
    """The row of z (n, d) nearest the mean of its standardised columns (constant columns only centred)."""
    return int(np.argmin(np.linalg.norm(standardised(z), axis=1)))


def greedy_variance_rows(s: np.ndarray, hypers: KernelHypers, k: int, first: int) -> tuple[np.ndarray, np.ndarray]:
    """``k`` rows of the GP inputs s (n, d) by the greedy rule of the module docstring from row
    ``first``: the rows in the order chosen, and the relative variance v each had when chosen
    (n_out for the first)."""
    n = s.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"greedy_variance_rows: k = {k} rows of {n}")
    if not 0 <= first < n:
        raise ValueError(f"greedy_variance_rows: first row {first} of {n}")
    st = torch.as_tensor(np.ascontiguousarray(s, dtype=np.float64))
    prior = hypers.outputscale.numpy()  # σ_f² (o,): k(s, s) of the stationary kernel
    noise = hypers.noise.numpy()
    n_out = prior.shape[0]
    var = np.repeat(prior[:, None], n, axis=1)  # σ_o²(s | S), (o, n)
    W = np.zeros((n_out, k, n))  # L⁻¹ K(S, ·) per output
    chosen, scores = [], []
    candidate = first
    for step in range(k):
        chosen.append(candidate)
        scores.append(float((var[:, candidate] / prior).sum()))
        if step == k - 1:
            break
        with torch.no_grad():
            k_row = kernel_matrix(hypers, st[candidate:candidate + 1], st)[:, 0, :].numpy()  # (o, n)
        w_p = W[:, :step, candidate]  # (o, step)
        d = np.sqrt(np.maximum(prior + noise - (w_p * w_p).sum(1), 0.0))
        W[:, step, :] = (k_row - np.einsum("os,osn->on", w_p, W[:, :step, :])) / d[:, None]
        var -= W[:, step, :] ** 2
        score = (np.maximum(var, 0.0) / prior[:, None]).sum(0)
        score[chosen] = -np.inf
        candidate = int(np.argmax(score))
    return np.asarray(chosen, dtype=np.int64), np.asarray(scores)
