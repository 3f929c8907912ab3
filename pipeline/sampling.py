"""Data collection by uniform sampling: one hold period from uniformly drawn (x, u)."""

from __future__ import annotations

import zlib

import numpy as np

from pipeline.plants.base import Plant


def dataset_rng(seed: int, dataset: str) -> np.random.Generator:
    """A generator fixed by (seed, dataset name), independent across datasets."""
    return np.random.default_rng([int(seed), zlib.crc32(dataset.encode())])


def sample_uniform_transitions(plant: Plant, n: int, period: float, state_low, state_high,
                               input_low, input_high, rng: np.random.Generator):
    """x ~ U(state_low, state_high), u ~ U(input_low, input_high), x_next = plant after T.

    Returns x (n, nx), u (n, nu), x_next (n, nx).
    """
    x = rng.uniform(np.asarray(state_low), np.asarray(state_high), size=(n, len(state_low)))
    u = rng.uniform(np.asarray(input_low), np.asarray(input_high), size=(n, len(input_low)))
    x_next = np.empty_like(x)
    for i in range(n):
        plant.reset(x[i])
        x_next[i] = plant.step(u[i], period)
    return x, u, x_next
