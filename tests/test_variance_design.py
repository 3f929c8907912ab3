"""The uncertainty-driven design (pipeline/variance_design.py, ``design: variance``): its score
against the posterior's closed form, its box, its choice, and the collect stage running it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import compose_config, fit_settings, pendulum

from pipeline.errors import ConfigError
from pipeline.gp.training import fit_record
from pipeline.plants.analytic import AnalyticPlant
from pipeline.config import check
from pipeline.variance_design import Box, most_uncertain, relative_variance, sample_by_variance

T = 0.05
BOX = Box(np.array([-math.pi, -5.0]), np.array([math.pi, 5.0]), np.array([-0.6]), np.array([0.6]), angles=(0,))


def _data(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(BOX.state_low, BOX.state_high, size=(n, 2))
    u = rng.uniform(BOX.input_low, BOX.input_high, size=(n, 1))
    return x, u, pendulum().step_numpy(x, u, T, 5)


def _fit(x, u, x_next):
    return fit_record(x, u, x_next, pendulum().coordinates, ["theta", "theta_dot", "u"], None, T,
                      fit_settings(restarts=2), "swingup")


def test_relative_variance_is_the_posteriors_fraction_of_its_prior():
    """Σ_i σ_i²/σ_f,i²: near 0 at a training point (noise 1e-4 of the prior at most), the number of
    outputs far from the data (the kernel's correlation vanishes), and the closed form
    1 − k*ᵀ (K + σ_n² I)⁻¹ k* / σ_f² in between, per output."""
    x, u, x_next = _data(12)
    record = _fit(x, u, x_next)
    at_data = relative_variance(record, x, u)
    assert (at_data < 1e-3).all()
    far = relative_variance(record, np.array([[0.0, 1e5]]), np.array([[1e5]]))  # θ̇, u far outside
    np.testing.assert_allclose(far, [2.0], atol=1e-9)
    posterior = record.posterior()
    s = np.array([[0.3, 1.0, 0.1]])
    expected = 0.0
    for i in range(2):
        h = posterior.hypers
        k_xx = np.array([[float(h.outputscale[i])]])
        from pipeline.gp.kernel import kernel_matrix
        import torch

        S = posterior.inputs
        K = kernel_matrix(h, S, S)[i].numpy() + float(h.noise[i]) * np.eye(len(S))
        k = kernel_matrix(h, torch.as_tensor(s), S)[i].numpy()  # (1, M)
        expected += (k_xx - k @ np.linalg.solve(K, k.T))[0, 0] / k_xx[0, 0]
    np.testing.assert_allclose(relative_variance(record, s[:, :2], s[:, 2:]), [expected], rtol=1e-6)


def test_the_box_wraps_angles_and_bounds_the_rest():
    x = np.array([[3.5, 0.0], [-3.5, 4.0], [0.0, 5.5]])
    wrapped = BOX.wrap(x)
    np.testing.assert_allclose(wrapped[:, 0], [3.5 - 2 * math.pi, -3.5 + 2 * math.pi, 0.0])
    np.testing.assert_array_equal(BOX.inside(wrapped, np.array([[0.0], [0.6], [0.0]])), [True, True, False])
    assert not BOX.inside(wrapped[:1], np.array([[0.7]]))[0]


def test_the_choice_is_the_least_known_point_inside_the_box():
    """Among a training point, a point far from the data in the box, and one farther but outside
    the box (θ̇ = 9), it takes the one in the box; none inside: None."""
    x, u, x_next = _data(12)
    record = _fit(x, u, x_next)
    grid = np.stack(np.meshgrid(np.linspace(-3.0, 3.0, 13), np.linspace(-4.8, 4.8, 13)), -1).reshape(-1, 2)
    far_in = grid[np.argmax(np.linalg.norm(grid[:, None] - x[None], axis=2).min(1))]  # the grid point farthest from data
    assert np.linalg.norm(x - far_in, axis=1).min() > 1.0
    cand_x = np.vstack([x[3], far_in, [0.0, 9.0]])
    cand_u = np.array([u[3], [0.55], [0.5]])
    index, score = most_uncertain(record, BOX, cand_x, cand_u)
    assert index == 1
    assert score == pytest.approx(relative_variance(record, BOX.wrap(cand_x[1:2]), cand_u[1:2])[0], rel=1e-12)
    assert most_uncertain(record, BOX, cand_x[2:], cand_u[2:]) is None


class _CountingPlant(AnalyticPlant):
    """The analytic pendulum, counting its resets and holds."""

    def __init__(self):
        super().__init__(pendulum(), 1e-3)
        self.resets = self.holds = 0

    def reset(self, x):
        self.resets += 1
        super().reset(x)

    def step(self, u, period):
        self.holds += 1
        return super().step(u, period)


def test_sample_by_variance_starts_uniform_then_adds_the_plans_least_known_points():
    plant = _CountingPlant()
    grid = np.stack(np.meshgrid(np.linspace(-3.0, 3.0, 7), np.linspace(-4.5, 4.5, 5)), -1).reshape(-1, 2)
    grid_u = np.tile([[0.3]], (len(grid), 1))
    chosen_scores = []

    def plans(record):
        return grid, grid_u

    def fit(x, u, x_next):
        record = _fit(x, u, x_next)
        chosen_scores.append(relative_variance(record, grid, grid_u).max())
        return record

    runs = [sample_by_variance(plant, 9, T, BOX, 4, np.random.default_rng(7), fit, plans) for _ in range(2)]
    assert plant.resets == plant.holds == 2 * 9  # the plant: one reset and one hold per kept sample, nothing else
    (x, u, x_next, sources), again = runs
    for a, b in zip(runs[0][:3], again[:3]):
        np.testing.assert_array_equal(a, b)  # deterministic
    first = np.random.default_rng(7)
    np.testing.assert_array_equal(x[:4], first.uniform(BOX.state_low, BOX.state_high, size=(4, 2)))
    assert sources[:4] == ["uniform"] * 4 and all(isinstance(s, float) for s in sources[4:])
    np.testing.assert_allclose(sources[4:], chosen_scores[:5], rtol=1e-12)  # each the grid's largest (first run)
    assert len({tuple(p) for p in x[4:]}) == 5 and all(any((p == grid).all(1)) for p in x[4:])  # no point twice
    np.testing.assert_allclose(x_next, pendulum().step_numpy(x, u, T, 100), atol=1e-4)  # the plant's holds


def test_the_collect_stage_runs_the_design(tmp_path):
    """design: variance in collect: n transitions, the same ones with the fits in two worker
    processes, the design and its settings in the artifact's meta."""
    from pipeline.records import Transitions
    from stages import collect, factories

    overrides = ["stage=collect", "system=pendulum", f"paths.data={tmp_path}", "~system.datasets.phase",
                 "system.phase=null", "system.datasets.swingup.design=variance", "system.datasets.swingup.n=6",
                 "system.datasets.swingup.variance_rollout_s=1.0", "model.restarts=2"]
    results = []
    for workers in (1, 2):  # the fits in one process, then in two: the same samples
        with compose_config([*overrides, f"model.workers={workers}"]) as cfg:
            check(cfg)
            collect.run(cfg)
            data = Transitions.read(factories.catalog(cfg).transitions("swingup"))
        results.append(data)
    meta = results[0].meta
    assert len(results[0].x) == 6 and meta["design"] == "variance"
    assert meta["variance_initial"] == 4 and meta["variance_rollout_steps"] == 20
    assert meta["variance_sources"][:4] == ["uniform"] * 4 and all(isinstance(v, float) for v in meta["variance_sources"][4:])
    np.testing.assert_array_equal(results[0].x, results[1].x)
    np.testing.assert_array_equal(results[0].u, results[1].u)


@pytest.mark.parametrize("override, message", [
    ("system.datasets.swingup.variance_initial=40", "variance_initial: 40 exceeds n = 34"),
    ("system.closed_loop=null", "variance needs a hold task in system.closed_loop"),
    ("system.datasets.swingup.variance_rollout_s=-1", "variance_rollout_s"),
    ("system.closed_loop.dataset=phase", "not of 'swingup'"),
])
def test_design_settings_are_checked(override, message):
    extra = ["system.phase=null", "~system.datasets.phase"] if "closed_loop" in override else []
    with compose_config(["stage=collect", "system=pendulum", "system.datasets.swingup.design=variance", override,
                         *extra]) as cfg:
        with pytest.raises(ConfigError, match=message):
            check(cfg)
