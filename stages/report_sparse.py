"""The sparse GP's report section: what it was fitted on, its bound, and how far its mean and
Jacobian are from the exact GP's on the same data (the fit's ``exact_check``)."""

from __future__ import annotations

from stages import factories
from stages.report_common import fmt


def section(cfg, dataset: str, one_step: dict[str, float]) -> tuple[dict, list[str]]:
    """(metrics, Markdown lines) for dataset ``dataset``'s gp_sparse record; ``one_step``: each MPC
    model's mean one-step prediction error along its own closed loop."""
    catalog, coords = factories.catalog(cfg), factories.coordinates(cfg)
    record = factories.read_gp_model(cfg, catalog.gp_sparse_model(dataset))
    sp = record.meta["sparse"]
    outputs = [coords.state_names[i] for i in record.meta["output_index"]]
    metrics = {"n_train": sp["n_train"], "n_inducing": sp["n_inducing"], "hypers": sp["hypers"],
               "neg_bound_per_point": dict(zip(outputs, sp["neg_bound_per_point"]))}
    how = ("the exact GP's hyperparameters (fitted on the inducing points), restandardised to all the targets"
           if sp["hypers"] == "subset" else
           f"L-BFGS (at most {sp['max_iter']} iterations per output) on the collapsed bound (Titsias 2009; "
           "GPyTorch's SGPR objective), the inducing points fixed, started from the exact GP's hyperparameters")
    lines = [f"## Sparse GP on dataset `{dataset}` (not in the paper)", "",
             f"`gp_sparse` conditions on all {sp['n_train']} transitions of dataset `{dataset}` through "
             f"{sp['n_inducing']} inducing points: the real rows the clustering kept, the same points `gp` is "
             f"fitted on, so both controllers evaluate a GP of {sp['n_inducing']} points per step. "
             f"Hyperparameters: {how}. The posterior mean and its Jacobian go through the same fast path as "
             "the exact GP's (pipeline/gp/sparse.py, pipeline/gp/fast.py)."]
    if "gp_sparse" in one_step and "gp" in one_step:
        lines[-1] += (" Having seen every transition it has no held-out rows (— in the held-out one-step error "
                      "above); along each controller's own closed loop, on states no model was fitted on, its mean "
                      f"one-step error is {fmt(one_step['gp_sparse'])} against {fmt(one_step['gp'])} for `gp` (one "
                      "run each, seed 0; the two runs visit different states).")
        metrics["closed_loop_one_step_error"] = {k: one_step[k] for k in ("gp_sparse", "gp")}
    lines.append("")
    check = sp.get("exact_check")
    header = "| output | −bound per point |"
    if check is not None:
        metrics["exact_check"] = {"points": check["points"],
                                  "mean_rmse_over_std": dict(zip(outputs, check["mean_rmse_over_std"])),
                                  "jacobian_relative": dict(zip(outputs, check["jacobian_relative"]))}
        lines += [f"Against the exact GP on all {sp['n_train']} points with the same hyperparameters, at "
                  f"{check['points']} evenly spaced training inputs: the RMS mean error over the std of that "
                  "output's Δx, and ‖J_sparse − J_exact‖_F / ‖J_exact‖_F of the Jacobian ∂m/∂s (one fit, seed 0).",
                  ""]
        header += " mean error (RMS / std) | Jacobian error (relative) |"
    lines += [header, "|---|---|" + ("---|---|" if check is not None else "")]
    for i, name in enumerate(outputs):
        row = f"| {name} | {fmt(sp['neg_bound_per_point'][i])} |"
        if check is not None:
            row += f" {check['mean_rmse_over_std'][i]:.1e} | {check['jacobian_relative'][i]:.1e} |"
        lines.append(row)
    return metrics, lines
