"""The fit of one dataset, from transitions to a GPModel record: what stage=fit and the API share."""

from __future__ import annotations

import numpy as np

from pipeline.gp.fit import FitSettings, fit_gps
from pipeline.gp.kernel import lengthscales_in_spread
from pipeline.gp.layout import input_index, output_layout
from pipeline.records import GPModel
from pipeline.systems.base import Coordinates


def fit_record(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, coords: Coordinates, gp_inputs: list[str],
               gp_outputs: list[str] | None, period: float, settings: FitSettings, dataset: str,
               residual_of: dict | None = None) -> GPModel:
    """The GPModel record of these transitions (no file written).

    s = [x; u][:, input_index(gp_inputs)], y = (x_next − x)[:, output_index]; periodic dims: the
    gp_inputs that are angle states. The meta holds the hyperparameters, the target
    standardisation, the layout, the prior mean and the lengthscales in units of the input spread.

    With ``residual_of`` (``{"model": import path, "params": {...}, "substeps": n}``, an analytic
    model's RK4 map F over ``period``) the targets are its residual y = (x_next − F(x, u))[:,
    output_index] and the record's dynamics are F + the GP (:class:`pipeline.dynamics.ResidualDynamics`);
    every output is learned (no planar kinematics: F propagates the states the GP leaves out).
    """
    index = input_index(coords, gp_inputs)
    outputs, kinematics = output_layout(coords, gp_outputs)
    s = np.concatenate([x, u], axis=1)[:, index]
    if residual_of is None:
        y = (x_next - x)[:, outputs]
    else:
        y = (x_next - nominal_dynamics(residual_of, period).predict(x, u))[:, outputs]
        kinematics = None
    s, y = np.ascontiguousarray(s), np.ascontiguousarray(y)  # the layout a saved record reads back with
    periodic = [i for i, n in enumerate(gp_inputs) if n in coords.angle_states]
    rbf = [i for i, n in enumerate(gp_inputs) if n not in coords.angle_states]
    hypers, y_mean, y_std, losses = fit_gps(s, y, periodic, rbf, settings)
    meta = {"hypers": hypers.to_dict(), "y_mean": y_mean.tolist(), "y_std": y_std.tolist(),
            "neg_mll_per_point": losses, "gp_inputs": list(gp_inputs), "input_index": index,
            "output_index": outputs, "kinematics": kinematics,
            "state_names": list(coords.state_names), "input_names": list(coords.input_names),
            "angle_states": list(coords.angle_states), "period": period, "dataset": dataset,
            "mean": settings.mean, "lengthscales_in_spread": lengthscales_in_spread(hypers, s)}
    if residual_of is not None:
        meta["residual_of"] = dict(residual_of)
    return GPModel(s, y, meta)


def nominal_dynamics(residual_of: dict, period: float):
    """The analytic model a residual GP corrects: RK4 of ``residual_of["model"]`` over ``period``."""
    from pipeline.dynamics import SystemDynamics
    from pipeline.systems import make_system

    system = make_system(residual_of["model"], residual_of["params"], "residual_of.model")
    return SystemDynamics(system, period, int(residual_of["substeps"]))
