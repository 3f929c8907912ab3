"""The fit of one dataset, from transitions to a GPModel record: what stage=fit and the API share."""

from __future__ import annotations

import numpy as np

from pipeline.gp.fit import FitSettings, fit_gps
from pipeline.gp.kernel import lengthscales_in_spread
from pipeline.gp.layout import input_index, output_layout
from pipeline.records import GPModel
from pipeline.systems.base import Coordinates


def fit_record(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, coords: Coordinates, gp_inputs: list[str],
               gp_outputs: list[str] | None, period: float, settings: FitSettings, dataset: str) -> GPModel:
    """The GPModel record of these transitions (no file written).

    s = [x; u][:, input_index(gp_inputs)], y = (x_next − x)[:, output_index]; periodic dims: the
    gp_inputs that are angle states. The meta holds the hyperparameters, the target
    standardisation, the layout, the prior mean and the lengthscales in units of the input spread.
    """
    index = input_index(coords, gp_inputs)
    outputs, kinematics = output_layout(coords, gp_outputs)
    s = np.concatenate([x, u], axis=1)[:, index]
    y = (x_next - x)[:, outputs]
    periodic = [i for i, n in enumerate(gp_inputs) if n in coords.angle_states]
    rbf = [i for i, n in enumerate(gp_inputs) if n not in coords.angle_states]
    hypers, y_mean, y_std, losses = fit_gps(s, y, periodic, rbf, settings)
    meta = {"hypers": hypers.to_dict(), "y_mean": y_mean.tolist(), "y_std": y_std.tolist(),
            "neg_mll_per_point": losses, "gp_inputs": list(gp_inputs), "input_index": index,
            "output_index": outputs, "kinematics": kinematics,
            "state_names": list(coords.state_names), "input_names": list(coords.input_names),
            "angle_states": list(coords.angle_states), "period": period, "dataset": dataset,
            "mean": settings.mean, "lengthscales_in_spread": lengthscales_in_spread(hypers, s)}
    return GPModel(s, y, meta)
