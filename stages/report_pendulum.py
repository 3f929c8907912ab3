"""The pendulum report: Figs. 2 and 3, the seed spread, metrics.json and report.md."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from pipeline import artifacts
from pipeline.errors import ArtifactError
from pipeline.figures import pendulum as figs
from pipeline.figures.common import ONE_STEP_WINDOW_S, coinciding_text, save
from pipeline.metrics import phase_errors
from pipeline.records import Rollout
from stages import factories
from stages.report_common import fmt as _fmt
from stages.report_common import NOT_IN_PAPER, TIMING_NOTE, figure_lines, load_run, outcome_list, write_outputs
from stages.report_models import LEARNED, TaskRow, comparison_section, headline, success_cell

log = logging.getLogger(__name__)

SWEPT = (*LEARNED, "true")  # the models a seed sweep may have run


def _run_metrics(run: Rollout) -> dict:
    return {"success": bool(run.meta["success"]), "time_to_upright_s": run.meta["time_to_target_s"],
            "mean_one_step_error": float(np.mean(run.one_step_error)),
            "max_one_step_error": float(np.max(run.one_step_error)),
            "max_abs_theta_dot": float(np.max(np.abs(run.x_next[:, 1]))),
            "qp_not_solved": run.qp_not_solved,
            "steps": len(run.t), "stop_reason": run.meta["stop_reason"]}


def _seed_sweep(cfg, sweep_dir: Path) -> dict | None:
    """Per-seed phase error and swing-up outcome from a multirun under ``sweep_dir``/seed_*."""
    rows = []
    for seed_dir in sorted(sweep_dir.glob("seed_*"), key=lambda p: int(p.name.split("_")[1])):
        job = factories.catalog(cfg).at(seed_dir)
        phase = artifacts.read_artifact(job.derived("phase"), artifacts.AFFINE_GRID)
        row = {"seed": int(seed_dir.name.split("_")[1]), "phase_rel_rms_error": phase.meta["rel_rms_error"]}
        for name in SWEPT:  # the sweep may run a subset (the true model is seed-independent)
            path = job.rollout(name)
            if path.exists():
                row[f"{name}_time_to_upright_s"] = Rollout.read(path).meta["time_to_target_s"]
        rows.append(row)
    if not rows:
        return None
    rel = np.array([r["phase_rel_rms_error"] for r in rows])
    out = {"n_seeds": len(rows), "per_seed": rows,
           "phase_rel_rms_error": {"median": float(np.median(rel)), "min": float(rel.min()),
                                   "max": float(rel.max()), "fraction_below_0.01": float(np.mean(rel <= 0.01))}}
    for name in SWEPT:
        key = f"{name}_time_to_upright_s"
        missing = [r["seed"] for r in rows if key not in r]
        if len(missing) == len(rows):
            continue  # a model the sweep did not run
        if missing:  # a sweep cut short: a rate over the finished seeds would not say so
            raise ArtifactError(f"{sweep_dir}: model {name} has no swing-up rollout for seed(s) {missing} "
                                f"(of {len(rows)}): rerun the seed sweep (`+experiment=pendulum_seeds`)")
        times = [r[key] for r in rows]
        ok = [t for t in times if t is not None]
        out[f"swingup_{name}"] = {"success_rate": len(ok) / len(times),
                                  "median_time_s": float(np.median(ok)) if ok else None}
    return out


def build(cfg) -> None:
    catalog = factories.catalog(cfg)
    out = catalog.report_dir()
    dpi = cfg.report.dpi
    phase_cfg, task = cfg.system.phase, cfg.system.closed_loop
    data_phase = factories.read_transitions(cfg, catalog.clustered(phase_cfg.dataset))
    data_swing = factories.read_transitions(cfg, catalog.clustered(task.dataset))
    grid = artifacts.read_artifact(catalog.derived("phase"), artifacts.AFFINE_GRID)
    gx, est, true = (artifacts.to_numpy(grid.frame, c) for c in ("x", "xdot_est", "xdot_true"))
    phase = {**phase_errors(true, est), "grid": int(grid.meta["grid"]), "period_s": grid.meta["period"],
             "rel_rms_error_by_model": {m: artifacts.read_artifact(catalog.derived("phase", m),
                                                                   artifacts.AFFINE_GRID).meta["rel_rms_error"]
                                        for m in LEARNED if catalog.derived("phase", m).exists()}}
    px, sx = data_phase.x, data_swing.x
    save(figs.dataset_figure(px, sx, data_swing.u), out / "fig2a_dataset.png", dpi)
    save(figs.phase_figure(gx, est, true, px, phase["grid"]), out / "fig2b_phase_portrait.png", dpi)
    save(figs.error_figure(gx, grid.frame["error"].to_numpy(), px, phase["grid"], phase["rel_rms_error"]),
         out / "fig2c_error_map.png", dpi)

    models = [str(m).lower() for m in task.models]
    runs = {name: load_run(cfg, name) for name in models}
    save(figs.swingup_figure(runs, u_max=float(cfg.mpc.u_hi[0]),
                             upright={name: run.meta["time_to_target_s"] for name, run in runs.items()}),
         out / "fig3a_swingup.png", dpi)
    save(figs.one_step_error_figure(runs), out / "fig3b_one_step_error.png", dpi)
    swingup = {name: _run_metrics(run) for name, run in runs.items()}
    if "gp" in swingup and "true" in swingup:
        tg, tt = swingup["gp"]["time_to_upright_s"], swingup["true"]["time_to_upright_s"]
        swingup["time_ratio_gp_over_true"] = tg / tt if tg is not None and tt else None
    period = runs[models[0]].period
    metrics = {
        "phase": phase, "swingup": swingup,
        "n_train": {"phase": len(data_phase), "swingup": len(data_swing)},
        "control_period_s": period,
    }
    if cfg.report.sweep:
        sweep = _seed_sweep(cfg, Path(cfg.report.sweep))
        if sweep is not None:
            metrics["seeds"] = sweep
            save(figs.seed_figure([r["seed"] for r in sweep["per_seed"]],
                                  [r["phase_rel_rms_error"] for r in sweep["per_seed"]],
                                  {n: [r[f"{n}_time_to_upright_s"] for r in sweep["per_seed"]]
                                   for n in SWEPT if f"{n}_time_to_upright_s" in sweep["per_seed"][0]}),
                 out / "seeds.png", dpi)
    rows = _comparison_rows(metrics, models)
    metrics["where_gp_helps"], comparison = comparison_section(rows, models, cfg)
    write_outputs(cfg, metrics, render_markdown(cfg, metrics, comparison, runs), runs, headline=headline(rows))
    log.info(f"report: {out}/ (phase rel RMS {phase['rel_rms_error']:.2e}; "
             + ", ".join(f"{n}: {m['time_to_upright_s']}" for n, m in swingup.items() if isinstance(m, dict)) + ")")


def _comparison_rows(m: dict, models: list[str]) -> list[TaskRow]:
    """The swing-up of this run and, over the seed sweep, each model's success rate."""
    sw, ph = m["swingup"], m["phase"]
    accuracy = TaskRow("phase_accuracy", f"phase plot from {m['n_train']['phase']} unactuated samples: relative RMS "
                       f"error of the derived ẋ on the {ph['grid']}×{ph['grid']} grid",
                       cells={k: _fmt(v) for k, v in ph["rel_rms_error_by_model"].items()},
                       score=dict(ph["rel_rms_error_by_model"]), better="lower", runs="one fit (seed 0)")
    row = TaskRow("swingup", f"swing-up from (−π, 0), n = {m['n_train']['swingup']}", cells={}, success={})
    for name in models:
        r = sw[name]
        row.cells[name] = success_cell(r["success"], f"{_fmt(r['time_to_upright_s'])} s" if r["success"] else "")
        row.success[name] = r["success"]
    rows = [accuracy, row]
    if "seeds" in m:
        s = m["seeds"]
        rates = {n: s[f"swingup_{n}"]["success_rate"] for n in SWEPT if f"swingup_{n}" in s}
        rows.append(TaskRow("swingup_success_over_seeds", f"swing-up success over seeds, n = {m['n_train']['swingup']}",
                            cells={n: f"{r:.0%}" for n, r in rates.items()}, score=rates, better="higher",
                            runs=f"{s['n_seeds']} seeds (data and fit)"))
    return rows


def render_markdown(cfg, m: dict, comparison: list[str], runs: dict | None = None) -> str:
    """The short report: numbers from ``m`` only, no hand-written results; ``comparison``: the
    where-the-GP-helps section."""
    ph, sw = m["phase"], m["swingup"]
    swing = cfg.system.datasets[cfg.system.closed_loop.dataset]
    lines = [
        "# Pendulum: reproduction of the paper's Figs. 2 and 3",
        "",
        "Generated by `python -m pipeline stage=report system=pendulum` (run by `dvc repro`); do not edit.",
        "",
        *comparison,
        "## Phase-plot accuracy (Fig. 2)",
        "",
        f"{m['n_train']['phase']} unactuated transitions of {ph['period_s']} s; kernel Periodic(θ) × RBF(θ̇). "
        f"On a {ph['grid']}×{ph['grid']} grid over θ ∈ [−π, π], θ̇ ∈ [−5, 5], the true field ẋ = f(x) against "
        "the derived continuous affine model A_c x + B_c u + C_c:",
        "",
        "| metric | value | target |", "|---|---|---|",
        f"| RMS error ‖ẋ − ẋ̂‖₂ | {_fmt(ph['rms_error'])} | |",
        f"| RMS true field | {_fmt(ph['rms_true_field'])} | |",
        f"| relative RMS error | {_fmt(ph['rel_rms_error'])} | ≤ 0.01 |",
        f"| max point error | {_fmt(ph['max_error'])} | |",
        "",
        *figure_lines([("fig2a_dataset.png", "data"), ("fig2b_phase_portrait.png", "phase"),
                       ("fig2c_error_map.png", "error")],
                      "Fig. 2: the random unactuated samples (37), the phase portrait of the continuous model "
                      "derived from the GP beside the true pendulum's, and the error over the state space.",
                      f"from {m['n_train']['phase']} samples the derived field's relative RMS error is "
                      f"{_fmt(ph['rel_rms_error'])} on the {ph['grid']}×{ph['grid']} grid, at most "
                      f"{_fmt(ph['max_error'])} at one point (left: the unactuated samples, circles, and the swing-up's "
                      "actuated ones, triangles coloured by u; middle: streamlines of the derived field beside the "
                      "true one, coloured by the speed ‖ẋ‖₂ on one scale for both, the unactuated samples on the "
                      "left; right: the error ‖ẋ − ẋ̂‖₂ over the grid with the samples)."),
        "## Swing-up (Fig. 3)",
        "",
        f"{m['n_train']['swingup']} actuated transitions, u ∈ [{_fmt(swing.input_low[0])}, "
        f"{_fmt(swing.input_high[0])}] N·m by the {swing.design} design, at the control period "
        f"T = {m['control_period_s']} s; LTV-MPC by Algorithm 1, horizon {cfg.mpc.horizon}, "
        f"u ∈ [{_fmt(cfg.mpc.u_lo[0])}, {_fmt(cfg.mpc.u_hi[0])}] N·m, "
        "in PyBullet from (−π, 0). Upright: |wrap(θ)| < 0.05 rad and |θ̇| < 0.2 rad/s held to the end.",
        "",
        "| MPC model | success | time to upright [s] | mean one-step error | QP not solved |",
        "|---|---|---|---|---|",
    ]
    for name, r in sw.items():
        if isinstance(r, dict):
            lines.append(f"| {name} | {r['success']} | {_fmt(r['time_to_upright_s'])} | "
                         f"{_fmt(r['mean_one_step_error'])} | {r['qp_not_solved']} |")
    ratio = sw.get("time_ratio_gp_over_true")
    lines += ["", f"Time ratio GP / true model: {_fmt(ratio)} (target ≤ 1.2).",
              *figure_lines([("fig3a_swingup.png", "swing-up"), ("fig3b_one_step_error.png", "one-step error")],
                            "Fig. 3: the GP-MPC, from 34 random actuated samples, swings the pendulum up from "
                            "(−π, 0) under |u| ≤ 0.6 about as fast as the MPC with the true model; the one-step "
                            "prediction error along the run.",
                            "upright — " + outcome_list({
                                name: (f"at {_fmt(r['time_to_upright_s'])} s" if r["success"] else "never")
                                for name, r in sw.items() if isinstance(r, dict)})
                            + " (▼ on the θ panel: each model's time to upright; the one-step error as a "
                            f"{ONE_STEP_WINDOW_S:g} s "
                            "rolling median over the faint raw trace)." + coinciding_text(runs or {}))]
    if "seeds" in m:
        s = m["seeds"]
        pr = s["phase_rel_rms_error"]
        lines += ["## Spread across seeds", "",
                  f"The same pipeline over {s['n_seeds']} seeds (new data, new restarts; Hydra multirun "
                  "`+experiment=pendulum_seeds`):", "",
                  f"- phase relative RMS error: median {_fmt(pr['median'])}, min {_fmt(pr['min'])}, "
                  f"max {_fmt(pr['max'])}; {pr['fraction_below_0.01']:.0%} of seeds ≤ 0.01"]
        for name in SWEPT:
            if f"swingup_{name}" in s:
                r = s[f"swingup_{name}"]
                median = "" if r["median_time_s"] is None else f", median time {_fmt(r['median_time_s'])} s"
                lines.append(f"- swing-up with the {name} model: success {r['success_rate']:.0%}{median}")
        swept = [n for n in SWEPT if f"{n}_time_to_upright_s" in s["per_seed"][0]]
        lines += ["", "| seed | phase rel. error | " + " | ".join(f"{n} time [s]" for n in swept) + " |",
                  "|---|---|" + "---|" * len(swept)]
        for r in s["per_seed"]:
            lines.append(f"| {r['seed']} | {_fmt(r['phase_rel_rms_error'])} | "
                         + " | ".join(_fmt(r[f"{n}_time_to_upright_s"]) for n in swept) + " |")
        lines += figure_lines([("seeds.png", "seeds")], NOT_IN_PAPER,
                              f"{s['n_seeds']} seeds (new data and restarts each): the phase error per seed, and "
                              "the swing-up time of each model per seed, the models of a seed side by side (a × "
                              "on the bottom \"failed\" row: no swing-up).")
    lines += ["## Controller step time", "", TIMING_NOTE, ""]
    return "\n".join(lines) + "\n"
