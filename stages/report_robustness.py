"""The robustness part of the hardware report: Figs. 6-7, the impulse sweep, its metrics and text."""

from __future__ import annotations

import math

import numpy as np

from pipeline.figures import segway as figs
from pipeline.figures.common import coinciding_text, names_and, save
from pipeline.records import PushSweep, Rollout
from stages import factories
from stages.report_common import NOT_IN_PAPER, figure_lines, fmt, identical_series, outcome_list, write_plot_csv
from stages.report_models import TaskRow, success_cell


def first_failure(rows: list[dict], model: str) -> float | None:
    """The smallest swept impulse at which ``model`` did not survive every push."""
    failed = [r["impulse"] for r in rows if r["model"] == model and r["pushes_survived"] < r["pushes"]]
    return min(failed) if failed else None


def _args(args: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in sorted(args.items())) or "as configured"


def _push_title(cfg) -> str:
    """The push figure's title: the test plant and its arguments, the pushes."""
    rb = cfg.system.robustness
    args = factories.plain(rb.plant_args)
    plant = cfg.system.plant.rsplit(".", 1)[-1]
    return (f"Pushes of {rb.push_impulse:g} N·s on the robustness test plant: {plant}\n"
            + (f"with {_args(args)} (system.robustness.plant_args)" if args else "as in the closed loops"))


def sweep_cell(row: dict) -> str:
    """``survived/pushes``, with the stop reason when a push was lost (a fall, or a non-finite prediction)."""
    cell = f"{row['pushes_survived']}/{row['pushes']}"
    return cell if row["pushes_survived"] == row["pushes"] else f"{cell} ({row['stop_reason']})"


def section(cfg, out, dpi: int) -> tuple[dict, list[str]]:
    rb = cfg.system.robustness
    system, catalog = factories.system_model(cfg, "the robustness report (ψ_eq)"), factories.catalog(cfg)
    models = [str(m).lower() for m in rb.models]
    runs = {name: Rollout.read(catalog.pushed_rollout(name)) for name in models}
    K = float(cfg.system.params.K)
    save(figs.push_figure(runs, list(system.state_names).index("psi"), system.psi_eq, K, list(rb.push_times),
                          title=_push_title(cfg)), out / "fig6_7_pushes.png", dpi)
    rows = PushSweep.read(catalog.push_sweep()).rows
    if rows:
        save(figs.sweep_figure(rows), out / "fig7b_impulse_sweep.png", dpi)
        impulses = sorted({r["impulse"] for r in rows})
        write_plot_csv(out / "impulse_sweep.csv", "impulse_Ns", impulses,
                       {m: [next((r["pushes_survived"] / r["pushes"] for r in rows
                                  if r["model"] == m and r["impulse"] == j), None) for j in impulses] for m in models})
    metrics = {name: {"pushes_survived": r.meta["pushes_survived"], "pushes": r.meta["pushes"], "fell": r.fell,
                      "stop_reason": r.stop_reason, "mean_one_step_error": float(np.mean(r.one_step_error))}
               for name, r in runs.items()}
    metrics.update(impulse_Ns=rb.push_impulse,
                   input_asymmetry={name: r.meta["input_asymmetry_Nm"] for name, r in runs.items()},
                   sweep=rows, first_failing_impulse={m: first_failure(rows, m) for m in models})
    logged, test = factories.plain(cfg.system.plant_args), factories.plain(rb.plant_args)
    lines = ["## Robustness (Figs. 6-7)", "",
             f"Data: {cfg.system.datasets[rb.dataset].n_clusters} points clustered from the same logs (the plant "
             f"{_args(logged)}). Test: the plant with {_args(test)} (a swinging weight for the twin); pushes of "
             f"{rb.push_impulse} N·s "
             f"over {rb.push_duration} s perpendicular to the wheel axis at t = {list(rb.push_times)} s while "
             "each controller holds the start position.", "",
             "| controller | pushes survived | fell | mean \\|T_l − T_r\\| after pushes [N·m] | mean one-step error |",
             "|---|---|---|---|---|"]
    for name in models:
        r = metrics[name]
        lines.append(f"| {name} | {r['pushes_survived']}/{r['pushes']} | {r['fell']} | "
                     f"{fmt(metrics['input_asymmetry'][name])} | {fmt(r['mean_one_step_error'])} |")
    lines += figure_lines(
        [("fig6_7_pushes.png", "pushes")],
        "Figs. 6–7: on the hardware, with data taken carrying a 2 kg weight and the test run with 4 kg "
        "swinging, the nominal-model MPC falls under pushes while the GP-MPC holds.",
        "pushes survived — " + outcome_list({name: f"{metrics[name]['pushes_survived']}/{metrics[name]['pushes']}"
                                             + (", fell" if metrics[name]["fell"] else "") for name in models})
        + " (one panel column per controller, controllers whose runs coincide sharing one; rows: wheel torques, "
        "body pitch ψ against the nominal model's ψ_eq (dashed; not the test plant's trim), one-step prediction "
        "error in state units; each kind of row on one y scale; grey dotted lines: the pushes)."
        + coinciding_text(runs))
    if rows:
        lines += ["Impulse sweep: pushes survived, and why a run that lost a push stopped (one run per "
                  "impulse and controller).", "",
                  "| impulse [N·s] | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
        for impulse in sorted({r["impulse"] for r in rows}):
            cells = [next((sweep_cell(r) for r in rows if r["impulse"] == impulse and r["model"] == m), "—")
                     for m in models]
            lines.append(f"| {impulse:g} | " + " | ".join(cells) + " |")
        lines += ["", "First impulse at which a controller loses a push: "
                  + ", ".join(f"{m}: {fmt(metrics['first_failing_impulse'][m])} N·s" for m in models) + ".",
                  *figure_lines([("fig7b_impulse_sweep.png", "sweep")], NOT_IN_PAPER,
                                "the fraction of pushes each controller survives against the push impulse, one "
                                "run per impulse and controller (seed 0: a single run each, not a rate); an "
                                "open marker: the run stopped on a non-finite model prediction, not a fall."
                                + _sweep_coinciding(rows))]
    return metrics, lines


def _sweep_coinciding(rows: list[dict]) -> str:
    """A caption sentence naming the controllers with the same survival at every impulse."""
    return "".join(f" {names_and(g)} survive the same pushes at every impulse: their lines lie on each other."
                   for g in identical_series(rows, "impulse", ("pushes_survived",)))


def comparison_rows(cfg, metrics: dict) -> list[TaskRow]:
    """The pushed hold (every push survived?) and the sweep's first lost impulse (higher is better;
    a controller that lost none is scored above the sweep's largest impulse), per controller."""
    rb = cfg.system.robustness
    models = [str(m).lower() for m in rb.models]
    held = TaskRow("pushes", f"{len(rb.push_times)} pushes of {rb.push_impulse:g} N·s on the robustness test plant", cells={},
                   success={})
    for name in models:
        r = metrics[name]
        ok = r["pushes_survived"] == r["pushes"]
        held.cells[name] = success_cell(ok, f"{r['pushes_survived']}/{r['pushes']}")
        held.success[name] = ok
    rows = [held]
    if metrics["sweep"]:
        top = max(r["impulse"] for r in metrics["sweep"])
        first = metrics["first_failing_impulse"]
        rows.append(TaskRow("first_failing_impulse_Ns", f"first impulse that loses a push (sweep up to {top:g} N·s)",
                            cells={m: (f"{first[m]:g} N·s" if first[m] is not None else f"none ≤ {top:g}")
                                   for m in models},
                            score={m: (first[m] if first[m] is not None else math.inf) for m in models},
                            better="higher", runs="one run per impulse (seed 0)"))
    return rows
