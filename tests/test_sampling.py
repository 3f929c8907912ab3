"""Where the training points go (pipeline/sampling.py, ``system.datasets.<name>.design``): the
uniform draws the paper's results were made with stay bit-identical, and the space-filling
designs keep their defining properties inside the state-input box."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.sampling import dataset_rng, sample_box

LOW, HIGH = [-np.pi, -5.0], [np.pi, 5.0]
U_LOW, U_HIGH = [-0.6], [0.6]


def test_uniform_is_the_papers_draw_order():
    """x ~ U(state box) first, then u ~ U(input box), from the dataset's generator."""
    x, u = sample_box(34, LOW, HIGH, U_LOW, U_HIGH, "uniform", dataset_rng(0, "swingup"))
    rng = dataset_rng(0, "swingup")
    np.testing.assert_array_equal(x, rng.uniform(LOW, HIGH, (34, 2)))
    np.testing.assert_array_equal(u, rng.uniform(U_LOW, U_HIGH, (34, 1)))


@pytest.mark.parametrize("n", [7, 12, 16])
def test_latin_hypercube_puts_one_point_in_each_stratum_of_each_coordinate(n):
    x, u = sample_box(n, LOW, HIGH, U_LOW, U_HIGH, "lhs", np.random.default_rng(3))
    z = np.column_stack([x, u])
    lo, hi = np.array(LOW + U_LOW), np.array(HIGH + U_HIGH)
    strata = np.floor((z - lo) / (hi - lo) * n).astype(int)
    for j in range(3):
        assert sorted(strata[:, j]) == list(range(n)), f"coordinate {j}"


def test_sobol_fills_the_box_more_evenly_than_uniform_draws():
    """Centred L2 discrepancy (scipy.stats.qmc) of 16 points in the unit cube, over 20 seeds: the
    scrambled Sobol' points' mean is well below the uniform draws' (measured: 0.0054 against 0.043)."""
    from scipy.stats import qmc

    lo, hi = np.array(LOW + U_LOW), np.array(HIGH + U_HIGH)

    def discrepancy(design, seed):
        x, u = sample_box(16, LOW, HIGH, U_LOW, U_HIGH, design, np.random.default_rng(seed))
        z = (np.column_stack([x, u]) - lo) / (hi - lo)
        assert np.all((z >= 0) & (z <= 1))
        return qmc.discrepancy(z)

    sobol = np.mean([discrepancy("sobol", s) for s in range(20)])
    uniform = np.mean([discrepancy("uniform", s) for s in range(20)])
    assert sobol < 0.3 * uniform, (sobol, uniform)


def test_designs_are_deterministic_per_seed_and_differ_across_seeds():
    for design in ("sobol", "lhs"):
        a = sample_box(10, LOW, HIGH, U_LOW, U_HIGH, design, np.random.default_rng(1))
        b = sample_box(10, LOW, HIGH, U_LOW, U_HIGH, design, np.random.default_rng(1))
        c = sample_box(10, LOW, HIGH, U_LOW, U_HIGH, design, np.random.default_rng(2))
        np.testing.assert_array_equal(a[0], b[0])
        assert not np.array_equal(a[0], c[0])


def test_an_unknown_design_is_refused():
    with pytest.raises(ValueError, match="uniform \\| sobol \\| lhs"):
        sample_box(4, LOW, HIGH, U_LOW, U_HIGH, "halton", np.random.default_rng(0))


def test_correlated_exploration_has_its_std_and_an_ar1_correlation():
    """exploration_noise with a correlation time τ: every step's std is the given one (stationary
    from the first step), the lag-j correlation a^j with a = exp(−T/τ); without τ: white, the
    very draws of rng.normal(0, std) (the collections before the option, bit for bit)."""
    from pipeline.sampling import exploration_noise

    std, T, tau = np.array([0.2, 0.5]), 0.05, 0.1
    a = np.exp(-T / tau)
    def path(seed: int) -> np.ndarray:
        noise = exploration_noise(std, tau, T, np.random.default_rng(seed))
        return np.array([noise() for _ in range(40)])

    paths = np.array([path(s) for s in range(3000)])  # (runs, steps, nu)
    np.testing.assert_allclose(paths[:, 0].std(0), std, rtol=0.05)  # the first step already stationary
    np.testing.assert_allclose(paths[:, 30].std(0), std, rtol=0.05)
    for lag in (1, 3):
        corr = np.mean(paths[:, 10] * paths[:, 10 + lag], axis=0) / std**2
        np.testing.assert_allclose(corr, a**lag, atol=0.05)
    white = exploration_noise(std, None, T, np.random.default_rng(4))
    np.testing.assert_array_equal([white() for _ in range(5)], np.random.default_rng(4).normal(0.0, std, (5, 2)))
    assert exploration_noise([0.0, 0.0], tau, T, np.random.default_rng(0)) is None


@pytest.mark.parametrize("overrides, message", [
    (["system=pendulum", "system.datasets.swingup.exploration_correlation_s=0.1"], "of method: mpc_task"),
    (["system=segway_sim", "system.datasets.goals.exploration_correlation_s=-0.1"], "exploration_correlation_s"),
])
def test_a_correlation_time_needs_positive_seconds_and_an_mpc_collection(overrides, message):
    from conftest import compose_config

    from pipeline.config import check
    from pipeline.errors import ConfigError

    with compose_config(overrides) as cfg:
        with pytest.raises(ConfigError, match=message):
            check(cfg)
