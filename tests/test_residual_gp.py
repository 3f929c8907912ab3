"""Residual learning (``system.residual_gp``, closed-loop model ``gp_residual``): a GP of what the
nominal model misses, x_{t+T} − F(x_t, u_t), on top of that model.

What a user relies on: the record's targets are exactly that residual; a saved record rebuilds
the same nominal-plus-GP model; with a mismatched plant and few points it predicts far better
than either the nominal model or a GP of the whole dynamics (the reason to have it); the
config refuses it where it cannot exist. The Jacobians against central differences, batching and
the save/load round trip are the dynamics contract's (tests/test_dynamics_contract.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import fit_settings, segway_params

from pipeline.config import GPMean, ModelConfig, lengthscale_bounds
from pipeline.dynamics import ResidualDynamics, SystemDynamics
from pipeline.gp.training import fit_record
from pipeline.records import GPModel
from pipeline.systems import Segway

T, SUBSTEPS = 0.05, 5
MODEL = ModelConfig()
GP_INPUTS = ["theta", "v", "theta_dot", "psi", "psi_dot", "u_left", "u_right"]
GP_OUTPUTS = ["theta", "v", "theta_dot", "psi", "psi_dot"]
EQ = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1383, 0.0])
SPREAD = np.array([1.0, 1.0, np.pi, 0.5, 0.5, 0.1, 0.5])
RESIDUAL_OF = {"model": "pipeline.systems.segway.Segway", "params": segway_params(), "substeps": SUBSTEPS}


def _nominal() -> SystemDynamics:
    return SystemDynamics(Segway(**segway_params()), T, SUBSTEPS)


def _plant() -> SystemDynamics:
    """The robot the nominal model gets wrong: body 20 % heavier, motor constant 10 % lower."""
    p = segway_params()
    return SystemDynamics(Segway(**{**p, "m_b": 1.2 * p["m_b"], "K": 0.9 * p["K"]}), T, SUBSTEPS)


def _states(seed: int, n: int):
    rng = np.random.default_rng(seed)
    return EQ + rng.uniform(-SPREAD, SPREAD, (n, 7)), rng.uniform(-2.0, 2.0, (n, 2))


def _fit(x, u, x_next, mean: GPMean, residual_of=None) -> GPModel:
    settings = fit_settings(restarts=1, max_iter=200, noise_floor=MODEL.noise_floor, noise_init=MODEL.noise_init,
                            period=MODEL.periodic_period, mean=mean.value,
                            lengthscale_bounds=lengthscale_bounds(MODEL, mean))
    return fit_record(x, u, x_next, Segway(**segway_params()).coordinates, GP_INPUTS, GP_OUTPUTS, T, settings,
                      "residual", residual_of)


def test_targets_are_the_nominal_models_residual():
    x, u = _states(0, 25)
    x_next = _plant().predict(x, u)
    record = _fit(x, u, x_next, MODEL.residual_mean, RESIDUAL_OF)
    outputs = record.meta["output_index"]
    np.testing.assert_array_equal(record.y, (x_next - _nominal().predict(x, u))[:, outputs])
    assert record.meta["residual_of"] == RESIDUAL_OF and record.meta["kinematics"] is None


def test_saved_record_rebuilds_nominal_plus_gp(tmp_path):
    x, u = _states(0, 25)
    record = _fit(x, u, _plant().predict(x, u), MODEL.residual_mean, RESIDUAL_OF)
    record.write(tmp_path / "m.parquet", config={})
    model = GPModel.read(tmp_path / "m.parquet").dynamics()
    assert isinstance(model, ResidualDynamics)
    xq, uq = _states(3, 8)
    gp_part = model.predict(xq, uq) - _nominal().predict(xq, uq)
    assert np.all(gp_part[:, :2] == 0.0), "X, Y are the nominal model's (not learned)"
    m, _ = model._fast(np.concatenate([xq, uq], axis=1)[:, record.meta["input_index"]])
    np.testing.assert_allclose(gp_part[:, 2:], m, rtol=0, atol=1e-15)


@pytest.mark.parametrize("n", [10, 20])
def test_few_points_beat_both_the_nominal_model_and_the_full_gp(n):
    """Held-out one-step RMS error on 200 states of the mismatched plant. Measured (one restart
    here, two for the note): at n = 10, residual 2.6e-4, full GP 1.2e-2, nominal 6.4e-3; at
    n = 20, 2.0e-4, 1.7e-3, 6.4e-3. The test asks for a 5x margin over each."""
    plant = _plant()
    x, u = _states(0, n)
    x_next = plant.predict(x, u)
    xq, uq = _states(5, 200)
    truth = plant.predict(xq, uq)

    def rmse(model) -> float:
        return float(np.sqrt(np.mean((model.predict(xq, uq) - truth)[:, 2:] ** 2)))

    residual = rmse(_fit(x, u, x_next, MODEL.residual_mean, RESIDUAL_OF).dynamics())
    full = rmse(_fit(x, u, x_next, GPMean.constant).dynamics())
    nominal = rmse(_nominal())
    assert residual < 0.2 * nominal, (residual, nominal)
    assert residual < 0.2 * full, (residual, full)


def test_exact_nominal_model_leaves_a_negligible_residual():
    """Data from the nominal model itself: the residual GP adds (almost) nothing to it."""
    nominal = _nominal()
    x, u = _states(0, 25)
    model = _fit(x, u, nominal.predict(x, u), MODEL.residual_mean, RESIDUAL_OF).dynamics()
    xq, uq = _states(5, 50)
    scale = np.abs(nominal.predict(xq, uq) - xq).max()
    assert np.abs(model.predict(xq, uq) - nominal.predict(xq, uq)).max() < 1e-6 * scale
