"""Data collection from the state-input box: one hold period from each drawn (x, u)."""

from __future__ import annotations

import math
import warnings
import zlib

import numpy as np

from pipeline.plants.base import Plant


def dataset_rng(seed: int, dataset: str) -> np.random.Generator:
    """A generator fixed by (seed, dataset name), independent across datasets."""
    return np.random.default_rng([int(seed), zlib.crc32(dataset.encode())])


def sample_box(n: int, state_low, state_high, input_low, input_high, design: str,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n points (x (n, nx), u (n, nu)) of the box [state_low, state_high] × [input_low, input_high].

    ``uniform``: x ~ U(state box), then u ~ U(input box), independent draws (the paper's).
    ``sobol``: the first n points of a scrambled Sobol' sequence in the joint (nx + nu)-cube,
    mapped affinely onto the box (its balance is exact for n a power of 2, and near it otherwise).
    ``lhs``: a Latin hypercube in the joint cube: each coordinate's n strata hold one point each.
    The scrambling and the hypercube's permutations are drawn from ``rng``.
    """
    lo = np.concatenate([np.asarray(state_low, dtype=float), np.asarray(input_low, dtype=float)])
    hi = np.concatenate([np.asarray(state_high, dtype=float), np.asarray(input_high, dtype=float)])
    nx = len(state_low)
    if design == "uniform":
        return (rng.uniform(lo[:nx], hi[:nx], size=(n, nx)), rng.uniform(lo[nx:], hi[nx:], size=(n, len(lo) - nx)))
    # scipy.stats loads in 0.7 s, a sixth of every stage's start-up: only the designs that need it pay it
    from scipy.stats import qmc

    if design == "sobol":
        with warnings.catch_warnings():  # n need not be a power of 2: the first n points are still space-filling
            warnings.filterwarnings("ignore", message="The balance properties of Sobol' points", category=UserWarning)
            cube = qmc.Sobol(len(lo), scramble=True, seed=rng).random(n)
    elif design == "lhs":
        cube = qmc.LatinHypercube(len(lo), seed=rng).random(n)
    else:
        raise ValueError(f"unknown design '{design}' (uniform | sobol | lhs)")
    points = lo + (hi - lo) * cube
    return points[:, :nx], points[:, nx:]


def sample_uniform_transitions(plant: Plant, n: int, period: float, state_low, state_high,
                               input_low, input_high, rng: np.random.Generator, design: str = "uniform"):
    """(x, u) from the box by ``design`` (:func:`sample_box`), x_next = plant after T.

    Returns x (n, nx), u (n, nu), x_next (n, nx).
    """
    x, u = sample_box(n, state_low, state_high, input_low, input_high, design, rng)
    x_next = np.empty_like(x)
    for i in range(n):
        plant.reset(x[i])
        x_next[i] = plant.step(u[i], period)
    return x, u, x_next


def exploration_noise(std, correlation_s: float | None, period: float, rng: np.random.Generator):
    """The exploration noise added to each applied input, a function of no arguments returning (nu,),
    or None where ``std`` is all zero.

    ``correlation_s`` None: white, w_k ~ N(0, diag std²) independent per step. Else a stationary
    AR(1) (an Ornstein–Uhlenbeck process sampled every ``period``): w_0 ~ N(0, diag std²),
    w_{k+1} = a w_k + √(1 − a²) ε_k with a = exp(−T/τ), ε_k ~ N(0, diag std²): the same std at every
    step, correlation a^j between steps j apart, so the power sits below about 1/(2πτ) Hz.
    """
    std = np.asarray(std, dtype=np.float64)
    if not np.any(std > 0):
        return None
    if correlation_s is None:
        return lambda: rng.normal(0.0, std)
    a = math.exp(-period / correlation_s)
    state = {"w": None}

    def correlated() -> np.ndarray:
        w = state["w"]
        w = rng.normal(0.0, std) if w is None else a * w + math.sqrt(1.0 - a * a) * rng.normal(0.0, std)
        state["w"] = w
        return w.copy()

    return correlated
