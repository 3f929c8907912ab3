"""derive: the learned models' Jacobians → discrete (A, B, C) and continuous (A_c, B_c, C_c) on
the phase grid, one grid per fitted model (the GP's for the paper's Fig. 2; the affine-mean GP's
and the least-squares line's for the comparison)."""

from __future__ import annotations

import logging

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.affine import continuous_from_discrete
from pipeline.errors import ConfigError
from pipeline.metrics import phase_errors
from stages import factories

log = logging.getLogger(__name__)


def phase_grid(low, high, n: int) -> np.ndarray:
    """An n × n grid over [low₀, high₀] × [low₁, high₁], rows ordered with coordinate 0 fastest."""
    a, b = np.meshgrid(np.linspace(low[0], high[0], n), np.linspace(low[1], high[1], n))
    return np.column_stack([a.ravel(), b.ravel()])


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    phase = cfg.system.phase
    if phase is None:
        raise ConfigError(f"system '{cfg.system.name}' defines no phase-plot evaluation (system.phase)")
    catalog = factories.catalog(cfg)
    x = phase_grid(phase.low, phase.high, phase.grid)
    u = np.tile(np.asarray(phase.input, dtype=np.float64), (len(x), 1))
    xdot_true = factories.system_model(cfg, "the phase plot (true ẋ)").f_numpy(x, u)
    for model in factories.fitted_models(cfg, phase.dataset):
        summary = _derive_grid(cfg, catalog, model, x, u, xdot_true)
        log.info(f"derive: {model}: phase grid {phase.grid}x{phase.grid}: rel RMS error {summary['rel_rms_error']:.2e}")


def _derive_grid(cfg, catalog, model: str, x: np.ndarray, u: np.ndarray, xdot_true: np.ndarray) -> dict:
    """Model ``model``'s discrete (A, B, C) at every grid point, its continuous (A_c, B_c, C_c) and
    the field ẋ̂ = A_c x + B_c u + C_c against the true ẋ; the grid artifact; its error summary."""
    phase = cfg.system.phase
    src = factories.model_inputs(cfg, model, phase.dataset)[0]
    period = factories.dataset_config(cfg, phase.dataset).period
    dynamics = factories.dynamics_for(cfg, model, phase.dataset, period, "derive")
    A, B, C = dynamics.affine(x, u)
    A_c, B_c, C_c = continuous_from_discrete(A, B, C, dynamics.period)
    xdot_est = np.einsum("nij,nj->ni", A_c, x) + np.einsum("nij,nj->ni", B_c, u) + C_c
    err = np.linalg.norm(xdot_true - xdot_est, axis=1)
    frame = pl.DataFrame({
        "x": artifacts.array_column(x), "u": artifacts.array_column(u), "A": artifacts.array_column(A),
        "B": artifacts.array_column(B), "C": artifacts.array_column(C), "A_c": artifacts.array_column(A_c),
        "B_c": artifacts.array_column(B_c), "C_c": artifacts.array_column(C_c),
        "xdot_est": artifacts.array_column(xdot_est), "xdot_true": artifacts.array_column(xdot_true),
        "error": pl.Series(err, dtype=pl.Float64)})
    summary = phase_errors(xdot_true, xdot_est)
    config = {"phase": factories.plain(phase), "params": factories.plain(cfg.system.params)}
    if model != "gp":
        config["model"] = model
    artifacts.write_artifact(catalog.derived("phase", model), frame, artifacts.AFFINE_GRID, config=config,
                             inputs=[src], meta={"grid": phase.grid, "period": dynamics.period, **summary})
    return summary
