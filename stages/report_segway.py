"""The segway report: Fig. 4 (path, pitch, one-step error), model mismatch, the K sweep."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from pipeline import artifacts
from pipeline.figures import segway as figs
from pipeline.figures.common import ONE_STEP_WINDOW_S, coinciding_text, names_and, save
from pipeline.model_selection import LEFT_OUT
from pipeline.records import Rollout, Transitions
from stages import factories
from stages.report_common import (NOT_IN_PAPER, TIMING_NOTE, exploration_text, figure_lines, fmt, identical_series,
                                  load_run, outcome_list, write_outputs, write_plot_csv)
from stages.report_models import SWEPT, TaskRow, comparison_section, headline, success_cell

log = logging.getLogger(__name__)


def _run_metrics(run: Rollout) -> dict:
    m = run.meta
    return {"goals_reached": m["goals_reached"], "fell": m["fell"], "success": m["success"],
            "max_abs_pitch_dev": m["max_abs_pitch_dev"], "duration_s": m["duration_s"],
            "final_distance_m": m["final_distance_m"],
            "mean_one_step_error": float(np.mean(run.one_step_error)),
            "max_one_step_error": float(np.max(run.one_step_error)),
            "qp_not_solved": run.qp_not_solved, "stop_reason": run.stop_reason}


def _prediction_errors(cfg, dataset: str) -> dict:
    """One-step RMS error per state of the nominal model and of the learned models on the collected data.

    The learned models (``factories.fitted_models``: what this fit wrote) are scored on the
    transitions clustering did not keep (held out); "near equilibrium" is |ψ − ψ_eq| < 0.1 rad,
    |v| < 0.5 m/s, |ψ̇| < 0.5 rad/s. ``<model>_held_out_normalised``: the mean over states of the
    RMS error divided by the std of that state's held-out change Δx (1: predicting the mean change).
    """
    system, catalog = factories.system_model(cfg, "the segway report"), factories.catalog(cfg)
    data = factories.read_transitions(cfg, catalog.transitions(dataset, reading=True))
    kept = factories.read_transitions(cfg, catalog.clustered(dataset))
    x, u, x_next = data.x, data.u, data.x_next
    period = data.meta["period"]
    names = list(system.state_names)
    nominal = factories.analytic_dynamics(cfg, period).predict(x, u)
    held_out = np.setdiff1d(np.arange(len(x)), kept.source_row)
    psi, v, psi_dot = (names.index(n) for n in ("psi", "v", "psi_dot"))
    near = ((np.abs(x[:, psi] - system.psi_eq) < 0.1) & (np.abs(x[:, v]) < 0.5)
            & (np.abs(x[:, psi_dot]) < 0.5))

    def rms(err):
        return {n: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, n in enumerate(names)} if len(err) else None

    out = {"nominal_all": rms(nominal - x_next), "nominal_near_equilibrium": rms((nominal - x_next)[near]),
           "n_near_equilibrium": int(near.sum()), "n_held_out": int(len(held_out))}
    spread = np.std(x_next[held_out] - x[held_out], axis=0)
    learned = [m for m in factories.fitted_models(cfg, dataset) if m not in factories.ALL_ROWS_MODELS]  # no held-out rows
    for name in [*learned, "nominal"]:
        dyn = factories.dynamics_for(cfg, name, dataset, period, "report")
        err = dyn.predict(x[held_out], u[held_out]) - x_next[held_out]
        out[f"{name}_held_out"] = rms(err)
        ratio = np.sqrt(np.mean(err ** 2, axis=0))[spread > 0] / spread[spread > 0]
        out[f"{name}_held_out_normalised"] = float(np.mean(ratio)) if len(err) else None
    if "gp_select" in learned:  # chosen by this very score, or (too few rows) by the leave-one-out error
        selection = artifacts.read_meta(catalog.gp_select_model(dataset), artifacts.GP_MODEL)["selection"]
        out["gp_select_chosen_on_held_out"] = selection["reason"] == LEFT_OUT
    return out



def _points_sweep(cfg, sweep_dir: Path, main_rows: list[dict]) -> list[dict]:
    """Outcome per training-set size and learned model from a multirun under ``sweep_dir``/k_*
    (one run each: ``k_<K>/``, or this seed's ``k_<K>/seed_<seed>/`` of a curve over seeds), plus
    the main run's rows; sorted by K, then model."""
    rows = list(main_rows)
    for k_dir in sweep_dir.glob("k_*"):
        seeded = k_dir / f"seed_{cfg.seed}"
        if not seeded.is_dir() and any(k_dir.glob("seed_*")):
            continue  # a curve over seeds without this seed
        job = factories.catalog(cfg).at(seeded if seeded.is_dir() else k_dir)
        n_train = len(Transitions.read(job.clustered(cfg.system.closed_loop.dataset)))
        for model in SWEPT:
            if job.rollout(model).exists():
                meta = Rollout.read(job.rollout(model)).meta
                rows.append({"n_train": n_train, "model": model, "goals_reached": meta["goals_reached"],
                             "fell": meta["fell"], "success": meta["success"]})
    return sorted(rows, key=lambda r: (r["n_train"], SWEPT.index(r["model"])))


def min_points(rows: list[dict]) -> dict[str, int | None]:
    """Per model, the smallest K at which it reached every goal without falling (None: never)."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    return {m: min((r["n_train"] for r in rows if r["model"] == m and r["success"]), default=None) for m in models}


PAPER_GOAL_FIGURE = {
    4: "Fig. 4: in simulation, the GP-MPC learned from 180 of 1000 transitions drives the segway through the "
       "goal sequence (the next goal once within 1 m) while keeping its balance.",
    5: "Fig. 5: on the hardware, the GP-MPC learned from 130 points moves the segway forward to the goal.",
}


def figure_number(cfg) -> int:
    """The paper's figure this report regenerates: 5 (hardware, move forward) or 4 (simulation)."""
    return 5 if cfg.system.logs is not None else 4


def build(cfg) -> None:
    catalog = factories.catalog(cfg)
    out = catalog.report_dir()
    dpi, task = cfg.report.dpi, cfg.system.closed_loop
    system = factories.system_model(cfg, "the segway report")
    collected = factories.read_transitions(cfg, catalog.transitions(task.dataset, reading=True))
    train = factories.read_transitions(cfg, catalog.clustered(task.dataset))
    models = [str(m).lower() for m in task.models]
    runs = {name: load_run(cfg, name) for name in models}
    goals = np.asarray(OmegaConf.to_container(task.goals), dtype=np.float64)
    psi_index = list(system.state_names).index("psi")
    fig = figure_number(cfg)
    save(figs.path_figure(runs, goals, task.goal_radius, title=_path_title(cfg)), out / f"fig{fig}a_path.png", dpi)
    save(figs.pitch_figure(runs, psi_index, system.psi_eq), out / f"fig{fig}b_pitch.png", dpi)
    save(figs.one_step_error_figure(runs), out / f"fig{fig}c_one_step_error.png", dpi)
    period = collected.meta["period"]
    metrics = {"goals_total": len(goals), "n_transitions": len(collected), "n_train": len(train),
               "exploration": {k: collected.meta.get(k) for k in ("exploration_std", "exploration_correlation_s")},
               "data_seconds": len(collected) * period, "control_period_s": period,
               **{name: _run_metrics(run) for name, run in runs.items()},
               "prediction_rms": _prediction_errors(cfg, task.dataset)}
    if "gp" in runs and cfg.report.sweep:
        main_rows = [{"n_train": len(train), "model": m, "goals_reached": metrics[m]["goals_reached"],
                      "fell": metrics[m]["fell"], "success": metrics[m]["success"]} for m in SWEPT if m in runs]
        rows = _points_sweep(cfg, Path(cfg.report.sweep), main_rows)
        metrics["points_sweep"] = rows
        metrics["min_points_all_goals"] = min_points(rows)
        ks = sorted({r["n_train"] for r in rows})
        write_plot_csv(out / "points.csv", "n_train", ks,
                       {m: [next((r["goals_reached"] for r in rows if r["model"] == m and r["n_train"] == k), None)
                            for k in ks] for m in dict.fromkeys(r["model"] for r in rows)})
        if len({r["n_train"] for r in rows}) > 1:
            save(figs.points_figure(rows, len(goals)), out / f"fig{fig}d_points.png", dpi)
    sections, rows = [], _comparison_rows(cfg, metrics, models)
    if cfg.system.robustness is not None:
        from stages import report_robustness

        metrics["robustness"], lines = report_robustness.section(cfg, out, dpi)
        sections.append(lines)
        rows += report_robustness.comparison_rows(cfg, metrics["robustness"])
    if cfg.system.offline is not None:
        from stages import report_offline

        metrics["offline"], lines = report_offline.section(cfg, out, dpi)
        sections.append(lines)
        rows += report_offline.comparison_rows(metrics["offline"])
    if cfg.system.datasets[task.dataset].sparse_gp:
        from stages import report_sparse

        metrics["sparse_gp"], lines = report_sparse.section(
            cfg, task.dataset, {name: metrics[name]["mean_one_step_error"] for name in models})
        sections.append(lines)
    metrics["where_gp_helps"], comparison = comparison_section(
        rows, [*models, *(cfg.system.robustness.models if cfg.system.robustness is not None else [])], cfg)
    markdown = render_markdown(cfg, metrics, system.psi_eq, comparison, runs)
    markdown += "".join("\n" + "\n".join(lines) + "\n" for lines in sections)
    if cfg.system.logs is not None:  # the hardware report's keys: move_forward.*, robustness.*
        metrics["move_forward"] = {"success": metrics["gp"]["success"],
                                   **{name: metrics.pop(name) for name in models}}
    write_outputs(cfg, metrics, markdown, runs, headline=headline(rows))
    log.info(f"report: {out}/")


def _path_title(cfg) -> str:
    """The path figure's title: the plant the closed loops ran on (a simulated twin of logged hardware,
    or the simulator ``system.plant``)."""
    if cfg.system.twin is not None:
        return "Goal reaching on the simulated hardware twin"
    return f"Goal reaching on {cfg.system.plant.rsplit('.', 1)[-1]}"


def _points_coinciding(rows: list[dict]) -> str:
    """A caption sentence naming the models whose goals-reached curves over K are identical."""
    return "".join(f" {names_and(g)} reach the same goals at every K: their lines lie on each other (the widest "
                   "line and largest markers drawn first)." for g in identical_series(rows, "n_train",
                                                                                     ("goals_reached", "fell")))


def _twin_text(cfg) -> str:
    """Where the logs came from, when the system records them itself (``system.twin``)."""
    if cfg.system.twin is None:
        return ""
    args = factories.plain(cfg.system.plant_args)
    parts = [f"{args['payload_mass']} kg unmodelled payload" if "payload_mass" in args else None,
             f"{args['actuation_delay']} s actuation delay" if "actuation_delay" in args else None,
             "sensor noise" if cfg.system.sensor_noise_std else None]
    described = ", ".join(p for p in parts if p) or "the plant as configured"
    return f" (recorded by `stage=twin_logs` from the simulated plant: {described}; see the system config)"


def _comparison_rows(cfg, m: dict, models: list[str]) -> list[TaskRow]:
    """The goal task, the held-out one-step error and the training-set sweep, per model."""
    task = cfg.system.closed_loop
    label = "move forward" if cfg.system.logs is not None else f"{m['goals_total']} goals"
    goals = TaskRow("move_forward" if cfg.system.logs is not None else "goals", f"{label} (K = {m['n_train']})",
                    cells={}, success={})
    for name in models:
        r = m[name]
        detail = f"{r['goals_reached']}/{m['goals_total']}" + (", fell" if r["fell"] else "")
        if task.final_radius is not None:
            detail += f", final error {fmt(r['final_distance_m'])} m"
        goals.cells[name], goals.success[name] = success_cell(r["success"], detail), bool(r["success"])
    p = m["prediction_rms"]
    held = TaskRow("held_out_one_step_error",
                   f"one-step error on the {p['n_held_out']} transitions clustering left out (RMS / std Δx)",
                   cells={}, score={}, better="lower", runs="one fit (seed 0)")
    for name in (*factories.fitted_models(cfg, task.dataset), "nominal"):
        v = p.get(f"{name}_held_out_normalised")
        if v is None:
            continue
        if name == "gp_select" and p.get("gp_select_chosen_on_held_out"):
            # chosen by this very score (its record's selection reason): shown, not held out, so not
            # in the verdict (chosen otherwise, e.g. on its training rows, these rows are held out)
            held.cells[name] = f"{fmt(v)} (chosen on these rows)"
        else:
            held.cells[name], held.score[name] = fmt(v), v
    rows = [goals, held]
    if "points_sweep" in m:
        least = m["min_points_all_goals"]
        rows.append(TaskRow("min_points_all_goals", "smallest K reaching every goal", cells={k: fmt(v) for k, v in least.items()},
                            score={k: (math.inf if v is None else float(v)) for k, v in least.items()},
                            better="lower", runs="one run per K (seed 0)"))
    return rows


def render_markdown(cfg, m: dict, psi_eq: float, comparison: list[str], runs: dict | None = None) -> str:
    """The short report: numbers from ``m`` only; ``comparison``: the where-the-GP-helps section."""
    task = cfg.system.closed_loop
    ds = cfg.system.datasets[task.dataset]
    goals = OmegaConf.to_container(task.goals)
    if cfg.system.logs is not None:
        title = ("# Segway hardware path" + (" (simulated twin)" if cfg.system.twin is not None else "")
                 + ": the paper's Fig. 5, move forward")
        source = (f"{m['n_transitions']} transitions ({m['data_seconds']:.0f} s at T = {m['control_period_s']} s) "
                  f"ingested from the logs {list(cfg.system.logs.files)}" + _twin_text(cfg) + "; ")
    else:
        title = ("# Segway simulation: reproduction of the paper's Fig. 4" if cfg.system.name == "segway_sim" else
                 f"# Segway simulation (`{cfg.system.name}`): the paper's Fig. 4 task, {m['n_transitions']} "
                 "transitions")
        source = (f"{m['n_transitions']} transitions ({m['data_seconds']:.0f} s at T = {m['control_period_s']} s) of "
                  f"the nominal-model MPC driving the goal sequence on {cfg.system.plant.rsplit('.', 1)[-1]}, "
                  f"with {exploration_text(m['exploration'])} added to its inputs for exploration; ")
    lines = [
        title,
        "",
        f"Generated by `python -m pipeline stage=report system={cfg.system.name}` (run by `dvc repro`); do not edit.",
        "",
        "## Data and model",
        "",
        source + f"reduced to {m['n_train']} by Ward agglomerative "
        "clustering of the standardised [x, u, Δx], keeping the real transition nearest each centroid. "
        f"One GP per learned state ({', '.join(ds.gp_outputs)}) on {', '.join(ds.gp_inputs)}; "
        "kernel Periodic(θ) × RBF-ARD(rest); X, Y propagated by midpoint kinematics from v and θ.",
        "",
        *comparison,
        "## Goal reaching",
        "",
        f"Goals {goals}, the next once within {task.goal_radius} m; the reference is a carrot at most "
        f"{task.goal_lookahead} m toward the goal. Fall: |ψ − ψ_eq| > {task.fall_pitch_limit} rad "
        f"(ψ_eq = {psi_eq:.4f}) or the body touching the ground. LTV-MPC (Algorithm 1) with horizon "
        f"{cfg.mpc.horizon}, |u| ≤ {cfg.mpc.u_hi[0]} (wheel command; torque K·u).",
        "",
        "| MPC model | goals reached | fell | max \\|ψ − ψ_eq\\| [rad] | mean one-step error | time [s] | QP not solved |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in (str(n).lower() for n in task.models):
        if name in m:
            r = m[name]
            lines.append(f"| {name} | {r['goals_reached']}/{m['goals_total']} | {r['fell']} | "
                         f"{fmt(r['max_abs_pitch_dev'])} | {fmt(r['mean_one_step_error'])} | "
                         f"{fmt(r['duration_s'])} | {r['qp_not_solved']} |")
    n = figure_number(cfg)
    lines += figure_lines(
        [(f"fig{n}a_path.png", "path"), (f"fig{n}b_pitch.png", "pitch"), (f"fig{n}c_one_step_error.png", "error")],
        PAPER_GOAL_FIGURE[n],
        "goals reached — " + outcome_list({name: f"{m[name]['goals_reached']}/{m['goals_total']}"
                                           + (", fell" if m[name]["fell"] else "")
                                           for name in (str(k).lower() for k in task.models) if name in m})
        + f" (left: the XY path of each MPC model with the goals and their {task.goal_radius:g} m reach circles; "
        "middle: the body pitch ψ over time against the nominal model's ψ_eq (dashed); right: each MPC's one-step "
        f"prediction error along its own run (lines: its {ONE_STEP_WINDOW_S:g} s rolling median; faint: the raw "
        "trace), ‖x̂ₜ₊₁|ₜ − xₜ₊₁‖₂, the unweighted 2-norm over the states in their own units (m, rad, m/s, "
        "rad/s): its plan's first predicted state against the plant's)."
        + coinciding_text(runs or {}))
    if "points_sweep" in m:
        rows, least = m["points_sweep"], m["min_points_all_goals"]
        models = list(dict.fromkeys(r["model"] for r in rows))
        lines += ["## Training-set size", "",
                  "Smallest K for which each MPC model reaches every goal without falling (one clustering, fit "
                  "and closed loop per K, seed 0; the paper's hardware used 100–130): "
                  + ", ".join(f"{mod}: **{fmt(least[mod])}**" for mod in models) + ".", "",
                  "| K | " + " | ".join(f"{mod}: goals (fell)" for mod in models) + " |",
                  "|---|" + "---|" * len(models)]
        for k in sorted({r["n_train"] for r in rows}):
            cells = [next((f"{r['goals_reached']}/{m['goals_total']}" + (" (fell)" if r["fell"] else "")
                           for r in rows if r["n_train"] == k and r["model"] == mod), "—") for mod in models]
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
        if len({r["n_train"] for r in rows}) > 1:
            lines += figure_lines([(f"fig{n}d_points.png", "points")], NOT_IN_PAPER,
                                  "goals reached against the training-set size K, one run per K and model "
                                  "(a black ×: it fell)." + _points_coinciding(rows))
    p = m["prediction_rms"]
    names = list(p["nominal_all"])
    lines += ["## PyBullet plant against the nominal model", "",
              "One-step RMS prediction error per state on the collected transitions: the nominal (reference) "
              "model on all of them and near equilibrium; it and the learned models (all fitted "
              "on the same points) on the transitions clustering did not keep. "
              "The PyBullet build differs from the reference model in the wheels' transverse inertia (J_w/2, the "
              "least a rigid body allows), in the yaw–pitch coupling terms and in contact.", "",
              "| state | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    rows = [("nominal_all", "nominal, all"),
            ("nominal_near_equilibrium", f"nominal, near eq. (n={p['n_near_equilibrium']})"),
            *((f"{m}_held_out", f"{m}, held out (n={p['n_held_out']})")
              for m in (*factories.fitted_models(cfg, cfg.system.closed_loop.dataset), "nominal"))]
    for key, label in rows:
        if p.get(key) is not None:
            lines.append(f"| {label} | " + " | ".join(fmt(p[key][n]) for n in names) + " |")
    lines += ["", "## Controller step time", "", TIMING_NOTE, ""]
    return "\n".join(lines) + "\n"
