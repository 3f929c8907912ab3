"""The fit of one dataset, from transitions to a GPModel record: what stage=fit and the API share."""

from __future__ import annotations

import numpy as np

from pipeline.gp.fit import FitSettings, fit_gps, target_standardisation
from pipeline.gp.kernel import KernelHypers, lengthscales_in_spread
from pipeline.gp.layout import input_index, output_layout
from pipeline.gp.sparse import SparseSettings
from pipeline.records import GPModel
from pipeline.systems.base import Coordinates


def training_arrays(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, base: np.ndarray, index: list[int],
                    outputs: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """s = [x; u][:, index] and y = (x_next − base)[:, outputs] (base: x, or a nominal model's
    prediction), C-ordered: the layout a saved record reads back with."""
    s = np.concatenate([x, u], axis=1)[:, index]
    return np.ascontiguousarray(s), np.ascontiguousarray((x_next - base)[:, outputs])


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
    if residual_of is None:
        s, y = training_arrays(x, u, x_next, x, index, outputs)
    else:
        s, y = training_arrays(x, u, x_next, nominal_dynamics(residual_of, period).predict(x, u), index, outputs)
        kinematics = None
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


LAYOUT_KEYS = ("gp_inputs", "input_index", "output_index", "kinematics", "state_names", "input_names",
               "angle_states", "period", "dataset")


def sparse_record(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, inducing_rows: np.ndarray, exact: GPModel,
                  settings: SparseSettings) -> GPModel:
    """The sparse GP record of all these transitions in ``exact``'s layout (a constant-mean GP
    fitted on the rows ``inducing_rows`` of them): inducing points Z = s[inducing_rows], its
    hyperparameters as the start (restandardised to all the targets), then
    :func:`pipeline.gp.sparse.fit_sparse_hypers`. The meta holds ``inducing_index`` and the
    negative bound per point."""
    from pipeline.gp.sparse import fit_sparse_hypers, restandardised

    m = exact.meta
    if m.get("mean", "constant") != "constant" or "residual_of" in m:
        raise ValueError("a sparse GP starts from a constant-mean GP of the increments")
    s, y = training_arrays(x, u, x_next, x, m["input_index"], m["output_index"])
    y_mean, y_std = target_standardisation(y)
    start = restandardised(KernelHypers.from_dict(m["hypers"]), np.asarray(m["y_std"]), y_std, settings.noise_floor)
    rows = np.asarray(inducing_rows, dtype=np.int64)
    hypers, bound, jitter = fit_sparse_hypers(s, y, s[rows], start, y_mean, y_std, settings)
    meta = {**{k: m[k] for k in LAYOUT_KEYS}, "hypers": hypers.to_dict(), "y_mean": y_mean.tolist(),
            "y_std": y_std.tolist(), "mean": "constant", "inducing_index": rows.tolist(),
            "sparse": {"hypers": settings.hypers, "n_inducing": int(len(rows)), "n_train": int(len(s)),
                       "neg_bound_per_point": bound, "max_iter": settings.max_iter, "jitter": jitter},
            "lengthscales_in_spread": lengthscales_in_spread(hypers, s)}
    return GPModel(s, y, meta)


def sparse_exact_check(record: GPModel, points: int, workers: int = 1) -> dict:
    """How far a sparse record's mean and Jacobian (through the fast path, as the controller
    evaluates them) are from the exact GP's on all its N points with the same hyperparameters,
    at ``points`` evenly spaced training inputs: per output the RMS mean error over the std of y,
    and ‖J_sparse − J_exact‖_F / ‖J_exact‖_F."""
    from pipeline.gp.fast import FastMeanJacobian
    from pipeline.gp.sparse import exact_mean_and_jacobian

    s, y, m = record.s, record.y, record.meta
    y_mean, y_std = np.asarray(m["y_mean"]), np.asarray(m["y_std"])
    query = s[np.unique(np.round(np.linspace(0, len(s) - 1, min(points, len(s)))).astype(np.int64))]
    ref_m, ref_j = exact_mean_and_jacobian(s, y, KernelHypers.from_dict(m["hypers"]), y_mean, y_std, query, workers)
    fast_m, fast_j = FastMeanJacobian(record.posterior())(query)
    return {"points": int(len(query)),
            "mean_rmse_over_std": (np.sqrt(np.mean((fast_m - ref_m) ** 2, axis=0)) / y_std).tolist(),
            "jacobian_relative": (np.linalg.norm(fast_j - ref_j, axis=(0, 2))
                                  / np.linalg.norm(ref_j, axis=(0, 2))).tolist()}


def nominal_dynamics(residual_of: dict, period: float):
    """The analytic model a residual GP corrects: RK4 of ``residual_of["model"]`` over ``period``."""
    from pipeline.dynamics import SystemDynamics
    from pipeline.systems import make_system

    system = make_system(residual_of["model"], residual_of["params"], "residual_of.model")
    return SystemDynamics(system, period, int(residual_of["substeps"]))
