"""ablations: the sweeps over seeds, summarised in reports/ablations/ (report.md, metrics.json,
headline.json, a figure and a CSV for `dvc plots`).

Two curves:

- the pendulum swing-up's success rate against the number of random actuated samples n
  (``ablations.pendulum_curve``: the multirun of ``+experiment=pendulum_data_curve``, one folder
  per n and seed, ``n_<n>/seed_<seed>/``). Per model and n: the successes over the seeds, the
  rate with its 95 % Wilson interval (:func:`pipeline.metrics.wilson_interval`) and the median
  time to upright among the successes; per model, the smallest n of the grid from which every
  larger n succeeds at least ``ablations.success_target`` of the time;
- the same curve with the samples placed by a space-filling design (``ablations.pendulum_designs``:
  ``<design>/n_<n>/seed_<seed>/`` of ``+experiment=pendulum_design_curve``; null: left out), each
  design's rates and smallest reliable n beside the uniform draws';
- a robot's push margin over seeds (``ablations.push_sweep``: the multirun of, e.g.,
  ``+experiment=segway_hw_push_seeds``, ``seed_<seed>/``, of system ``ablations.push_system``;
  null: left out). Per controller and
  impulse: the seeds whose run survived all its pushes, with the Wilson interval; per
  controller, the largest impulse up to which every impulse of the sweep is survived at least
  ``ablations.success_target`` of the time.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np

from pipeline import artifacts
from pipeline.catalog import Catalog
from pipeline.errors import ArtifactError
from pipeline.figures.ablations import success_curve_figure
from pipeline.figures.common import model_style, save
from pipeline.metrics import wilson_interval
from pipeline.records import PushSweep, Rollout, Transitions
from stages.report_common import (NOT_IN_PAPER, exploration_text, figure_lines, fmt, outcome_list, settings_yaml,
                                  write_plot_csv)
from stages.report_models import SWEPT, TaskRow, comparison_section, headline

log = logging.getLogger(__name__)

def _numbered(folder: Path, prefix: str) -> list[tuple[int, Path]]:
    """The job folders ``<prefix><k>`` under ``folder``, as (k, path) in the order of k."""
    pattern = re.compile(re.escape(prefix) + r"(\d+)")
    found = ((pattern.fullmatch(p.name), p) for p in folder.glob(f"{prefix}*"))
    return sorted((int(m.group(1)), p) for m, p in found if m)


def sweep_outcomes(sweep: Path, system: str, prefix: str = "n_",
                   experiment: str = "pendulum_data_curve") -> dict[str, dict[int, list[tuple[int, bool, float | None]]]]:
    """``{model: {n: [(seed, success, time), ...]}}`` of every finished job under ``sweep``
    (``<prefix><n>/seed_<seed>/``); time: the time to target (a hold task) or to the last goal (a
    goal task). A job whose rollouts are missing is an error naming it."""
    out: dict[str, dict[int, list]] = {}
    n_dirs = _numbered(sweep, prefix)
    if not n_dirs:
        raise ArtifactError(f"{sweep}: no {prefix}<n>/ job folders (run `python -m pipeline +experiment={experiment}`)")
    for n, n_dir in n_dirs:
        for seed, seed_dir in _numbered(n_dir, "seed_"):
            job = Catalog(seed_dir, Path("."), system)
            found = [m for m in SWEPT if job.rollout(m).exists()]
            if not found:
                raise ArtifactError(f"{seed_dir}: no closed-loop rollout (an unfinished job?)")
            for model in found:
                meta = Rollout.read(job.rollout(model)).meta
                if "success" not in meta:
                    raise ArtifactError(f"{job.rollout(model)}: the rollout records no task outcome ('success')")
                time = meta.get("time_to_target_s", meta.get("time_to_last_goal_s"))
                out.setdefault(model, {}).setdefault(n, []).append((seed, bool(meta["success"]), time))
    return out


def push_outcomes(sweep: Path, system: str) -> dict[str, dict[float, list[tuple[int, bool, float | None]]]]:
    """``{model: {impulse: [(seed, survived every push, None), ...]}}`` from each ``seed_<seed>/``
    job's push sweep; a job without one is an error naming it."""
    seed_dirs = _numbered(sweep, "seed_")
    if not seed_dirs:
        raise ArtifactError(f"{sweep}: no seed_<seed>/ job folders (run `python -m pipeline "
                            "+experiment=segway_hw_push_seeds`)")
    out: dict[str, dict[float, list]] = {}
    for seed, seed_dir in seed_dirs:
        path = Catalog(seed_dir, Path("."), system).push_sweep()
        if not path.exists():
            raise ArtifactError(f"{seed_dir}: no push sweep ({path.relative_to(seed_dir)}; an unfinished job?)")
        for row in PushSweep.read(path).rows:
            out.setdefault(row["model"], {}).setdefault(float(row["impulse"]), []).append(
                (seed, row["pushes_survived"] == row["pushes"], None))
    return out


def curve_rows(outcomes: dict, key: str = "n", timed: bool = True) -> list[dict]:
    """Per value of ``key`` (the data count n, the impulse): trials, successes, rate, its Wilson
    95 % interval and, if ``timed``, the median time among successes."""
    rows = []
    for x in sorted(outcomes):
        runs = outcomes[x]
        ok = [t for _, success, t in runs if success]
        row = {key: x, "trials": len(runs), "successes": len(ok), "rate": len(ok) / len(runs),
               "wilson_95": list(wilson_interval(len(ok), len(runs))), "seeds": sorted(seed for seed, _, _ in runs)}
        if timed:
            times = [t for t in ok if t is not None]
            row["median_time_s"] = float(np.median(times)) if times else None
        rows.append(row)
    return rows


def flat_success_rows(curves: dict, design: str, key: str = "n") -> list[dict]:
    """``curves`` ({model: rows of :func:`curve_rows`} by data count ``key``) as the flat records
    of ``metrics.json``'s ``curves.pendulum_swingup`` / ``curves.segway_goals``: one ``{design,
    model, count, seeds, success_rate, ci95, median_time_s}`` per (model, count)."""
    return [{"design": design, "model": m, "count": r[key], "seeds": r["trials"], "success_rate": r["rate"],
             "ci95": r["wilson_95"], "median_time_s": r.get("median_time_s")} for m, rows in curves.items()
            for r in rows]


def flat_survival_rows(curves: dict) -> list[dict]:
    """Push curves ({controller: rows by impulse}) as ``curves.push_survival``'s records:
    ``{controller, impulse, seeds, survival, ci95}``."""
    return [{"controller": m, "impulse": r["impulse"], "seeds": r["trials"], "survival": r["rate"],
             "ci95": r["wilson_95"]} for m, rows in curves.items() for r in rows]


def _reliable_edge(rows, key: str, target: float):
    """The ``key`` of the last row of the leading run of rows with a rate ≥ ``target`` (None: no such run)."""
    edge = None
    for row in rows:
        if row["rate"] < target:
            break
        edge = row[key]
    return edge


def smallest_reliable_n(rows: list[dict], target: float, key: str = "n") -> int | None:
    """The smallest count (``key``: n, K) of the grid from which every larger count succeeds at
    least ``target`` of the time."""
    return _reliable_edge(reversed(rows), key, target)


def largest_reliable_impulse(rows: list[dict], target: float) -> float | None:
    """The largest impulse up to which every impulse of the sweep is survived at least ``target``
    of the time."""
    return _reliable_edge(rows, "impulse", target)


def _at(rows: list[dict], key: str, x) -> dict | None:
    return next((r for r in rows if r[key] == x), None)


def _rate_cell(row: dict | None) -> str:
    """'k/n (lo–hi)': the successes and the 95 % interval of the rate; '—' where not run."""
    if row is None:
        return "—"
    return f"{row['successes']}/{row['trials']} ({row['wilson_95'][0]:.2f}–{row['wilson_95'][1]:.2f})"


def _rates(curves: dict[str, list[dict]], key: str, grid: list) -> dict[str, list]:
    """Each model's rate at each grid value (None where not run): the columns of a plot CSV."""
    return {m: [r["rate"] if r else None for r in (_at(rows, key, x) for x in grid)] for m, rows in curves.items()}


def run(cfg) -> None:
    ab = cfg.ablations
    out = Path(cfg.paths.reports) / "ablations"
    curves = {m: curve_rows(o) for m, o in sweep_outcomes(Path(ab.pendulum_curve), cfg.system.name).items()}
    target = float(ab.success_target)
    least = {m: smallest_reliable_n(rows, target) for m, rows in curves.items()}
    grid = sorted({r["n"] for rows in curves.values() for r in rows})
    seeds = _seeds(curves)
    runs = f"{len(seeds)} seeds per n (data, fit and closed loop each)"
    row = TaskRow("pendulum_smallest_n", f"pendulum swing-up: smallest n with ≥ {target:.0%} success at it and "
                  "every larger n of the grid", cells={m: fmt(least[m]) for m in curves},
                  score={m: (math.inf if least[m] is None else float(least[m])) for m in curves},
                  better="lower", runs=runs)
    rows, metrics, push_lines = [row], {"pendulum_swingup_vs_n": {"grid_n": grid, "seeds": seeds,
                                                                  "success_target": target, "curves": curves,
                                                                  "smallest_reliable_n": least}}, []
    dpi = cfg.report.dpi
    design_lines = []
    flat = {"pendulum_swingup": flat_success_rows(curves, "uniform")}  # one list per curve, for scripts
    if ab.pendulum_designs is not None:
        by_design, design_lines = design_section(cfg, curves, Path(ab.pendulum_designs), target, out, dpi)
        metrics["pendulum_swingup_by_design"] = by_design
        metrics[f"min_count_{round(100 * target)}"] = {"pendulum": {d: v["smallest_reliable_n"]
                                                                    for d, v in by_design.items()}}
        flat["pendulum_swingup"] = [r for d, v in by_design.items() for r in flat_success_rows(v["curves"], d)]
    segway_lines = []
    if ab.segway_curve is not None:
        segway, segway_row, segway_lines = segway_curve_section(cfg, Path(ab.segway_curve), target, out, dpi)
        metrics["segway_goals_vs_k"] = segway
        metrics.setdefault(f"min_count_{round(100 * target)}", {})[segway["system"]] = {
            "nominal_mpc_drive": segway["smallest_reliable_K"]}
        flat["segway_goals"] = flat_success_rows(segway["curves"], "nominal_mpc_drive", "K")
        rows.append(segway_row)
        if ab.segway_excitation is not None:
            by_excitation, excitation_lines = excitation_section(cfg, segway["curves"], Path(ab.segway_excitation),
                                                                 target, out, dpi)
            metrics["segway_goals_by_excitation"] = by_excitation  # its smallest K: on its own grid, here
            flat["segway_goals"] += flat_success_rows(by_excitation["correlated"]["curves"],
                                                      "nominal_mpc_drive_correlated", "K")
            segway_lines += excitation_lines
        if ab.segway_selection is not None:
            by_selection, selection_lines = selection_section(cfg, segway["curves"], Path(ab.segway_selection),
                                                              target, out, dpi)
            metrics["segway_goals_by_selection"] = by_selection
            flat["segway_goals"] += flat_success_rows(by_selection["variance"]["curves"],
                                                      "nominal_mpc_drive_variance_rows", "K")
            segway_lines += selection_lines
    else:
        for name in ("segway_excitation", "segway_selection"):
            if ab.get(name) is not None:
                log.warning(f"ablations: {ab.get(name)} left out: that curve is set beside the goal curve, and "
                            "ablations.segway_curve is null")
    if ab.push_sweep is not None:
        pushes, push_row, push_lines = push_section(cfg, Path(ab.push_sweep), target, out, dpi)
        metrics[f"{ab.push_system}_push_margin"] = pushes
        flat["push_survival"] = flat_survival_rows(pushes["curves"])
        rows.append(push_row)
    metrics["curves"] = flat
    comparison, section = comparison_section(rows, list(dict.fromkeys(m for r in rows for m in r.cells)), cfg)
    metrics["where_gp_helps"] = comparison
    save(success_curve_figure(curves, target, "random actuated samples n",
                              f"Pendulum swing-up from (−π, 0), |u| ≤ {fmt(float(cfg.mpc.u_hi[0]))} N·m"),
         out / "pendulum_data_curve.png", dpi)
    write_plot_csv(out / "pendulum_data_curve.csv", "n", grid, _rates(curves, "n", grid))
    artifacts.write_json_atomic(out / "metrics.json", metrics)
    artifacts.write_json_atomic(out / "headline.json", headline(rows))
    artifacts.write_bytes_atomic(out / "config.yaml", settings_yaml(cfg, "ablations").encode())
    artifacts.write_bytes_atomic(out / "report.md", (render_markdown(curves, least, grid, seeds, target, section,
                                                                     fmt(float(cfg.mpc.u_hi[0])))
                                                     + "\n".join(design_lines + segway_lines + push_lines)).encode())
    log.info(f"ablations: pendulum swing-up vs n over {len(seeds)} seeds: smallest reliable n "
             + ", ".join(f"{m}: {least[m]}" for m in curves) + f" -> {out}")


def render_markdown(curves, least, grid, seeds, target, comparison, u_max: str) -> str:
    models = list(curves)
    lines = ["# Ablations: results over seeds", "",
             "Generated by `python -m pipeline stage=ablations` (run by `dvc repro`) from the multiruns named "
             "below; do not edit. Each point is a rate over independent seeds, with its 95 % Wilson interval.", "",
             *comparison,
             "## Pendulum swing-up against the number of samples", "",
             f"For each n in {grid} and each of {len(seeds)} seeds ({seeds[0]}–{seeds[-1]}): n random actuated "
             "transitions (x, u ~ uniform, T = 0.05 s, new data per seed), the fits (restarts seeded by the seed) "
             f"and the swing-up from (−π, 0) with |u| ≤ {u_max} N·m, as in the paper's Fig. 3 "
             "(`+experiment=pendulum_data_curve`, the reduced grid CI runs; the full grid is one command, in "
             "the experiment's header).", "",
             "| n | " + " | ".join(f"{m}: success (95 % CI)" for m in models) + " | " +
             " | ".join(f"{m}: median time [s]" for m in models) + " |",
             "|---|" + "---|" * (2 * len(models))]
    for n in grid:
        rows = [_at(curves[m], "n", n) for m in models]
        time = [fmt(r["median_time_s"]) if r else "—" for r in rows]
        lines.append(f"| {n} | " + " | ".join(map(_rate_cell, rows)) + " | " + " | ".join(time) + " |")
    lines += figure_lines([("pendulum_data_curve.png", "success against n")],
                          "Fig. 3 shows one swing-up from 34 samples; no curve over data counts or seeds "
                          "(beyond the paper).",
                          f"the smallest n from which every larger n of the grid succeeds on ≥ {target:.0%} of the "
                          "seeds — " + outcome_list({m: fmt(least[m]) for m in models})
                          + " (left: the success rate with its 95 % Wilson interval, the models' bars at one n set a "
                          "little apart; right: the median time to upright among the seeds that succeeded, the "
                          "marker's area growing with their number).")
    return "\n".join(lines) + "\n"


def _box(ds) -> str:
    """'[lo, hi] × …' of a dataset's state and input box."""
    lo, hi = [*ds.state_low, *ds.input_low], [*ds.state_high, *ds.input_high]
    return " × ".join(f"[{fmt(float(a))}, {fmt(float(b))}]" for a, b in zip(lo, hi))


DESIGN_NAMES = {"uniform": "independent uniform draws (the paper's)", "sobol": "a scrambled Sobol' sequence",
                "lhs": "a Latin hypercube",
                "variance": "sequential, from {initial} uniform draws: each next sample at the plan point of the GP-MPC's "
                            "imagined swing-up ({steps} steps in the GP's own model; the plant is touched only for "
                            "the n samples) where the GP's posterior variance, relative to its prior, is largest"}


def _design_text(folder: Path, design: str, system: str) -> str:
    """A design's description; the variance design's settings from one of its jobs' data."""
    text = DESIGN_NAMES.get(design, design)
    if design != "variance":
        return text
    n, n_dir = _numbered(folder / design, "n_")[0]
    seed, _ = _numbered(n_dir, "seed_")[0]
    meta = _collected_meta(n_dir, system, seed, "swingup")
    return text.format(initial=meta["variance_initial"], steps=meta["variance_rollout_steps"])


def design_section(cfg, uniform: dict[str, list[dict]], folder: Path, target: float, out: Path,
                   dpi: int) -> tuple[dict, list[str]]:
    """The swing-up curve per sampling design: ``uniform`` (the data curve) and every
    ``<design>/`` sweep under ``folder``; metrics, figure, CSV and the Markdown section."""
    found = sorted(p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")) \
        if folder.is_dir() else []
    if "uniform" in found:  # uniform draws are the data curve's (ablations.pendulum_curve)
        log.warning(f"ablations: {folder / 'uniform'} left out: the uniform design is {cfg.ablations.pendulum_curve}")
        found.remove("uniform")
    if not found:
        raise ArtifactError(f"{folder}: no <design>/ sweep folders (run `python -m pipeline "
                            "+experiment=pendulum_design_curve '~system.datasets.phase'`)")
    designs = {"uniform": uniform, **{d: {m: curve_rows(o) for m, o in sweep_outcomes(folder / d, cfg.system.name)
                                          .items()} for d in found}}
    metrics = {d: {"curves": c, "smallest_reliable_n": {m: smallest_reliable_n(rows, target) for m, rows in c.items()}}
               for d, c in designs.items()}
    models = list(dict.fromkeys(m for c in designs.values() for m in c))
    grid = sorted({r["n"] for c in designs.values() for rows in c.values() for r in rows})
    seeds = sorted({s for c in designs.values() for s in _seeds(c)})
    lead = "gp" if "gp" in models else models[0]
    series = {f"{lead}, {d}": c[lead] for d, c in designs.items() if lead in c}
    dashes, marks = ["-", "--", ":", "-."], ["o", "s", "^", "D"]  # one model's colour, a dash and marker per design
    styles = {name: {**model_style(lead), "ls": dashes[k % 4], "marker": marks[k % 4]} for k, name in enumerate(series)}
    save(success_curve_figure(series, target, "actuated samples n", f"Pendulum swing-up by sampling design ({lead})",
                              legend_title="model, design", styles=styles), out / "pendulum_designs.png", dpi)
    write_plot_csv(out / "pendulum_designs.csv", "n", grid,
                   {f"{m}_{d}": col for d, c in designs.items() for m, col in _rates(c, "n", grid).items()})
    lines = ["", "## Pendulum swing-up by sampling design", "",
             f"The same chain and {len(seeds)} seeds as above, on each design's grid, with the n training points "
             "placed by "
             + ", ".join(f"`{d}`: " + _design_text(folder, d, cfg.system.name) for d in designs)
             + f" over the state-input box {_box(cfg.system.datasets.swingup)} (`system.datasets.swingup.design`; "
             "`+experiment=pendulum_design_curve`).", "",
             "| design | n | " + " | ".join(f"{m}: success (95 % CI)" for m in models) + " |",
             "|---|---|" + "---|" * len(models)]
    for d, c in designs.items():
        for n in sorted({r["n"] for rows in c.values() for r in rows}):  # the n this design's sweep ran
            lines.append(f"| {d} | {n} | " + " | ".join(_rate_cell(_at(c.get(m, []), "n", n)) for m in models) + " |")
    lines += ["", f"Smallest n from which every larger n of the grid succeeds on ≥ {target:.0%} of the seeds:", "",
              "| design | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
    for d, v in metrics.items():
        lines.append(f"| {d} | " + " | ".join(fmt(v["smallest_reliable_n"].get(m)) for m in models) + " |")
    lines += figure_lines([("pendulum_designs.png", "success against n by design")],
                          NOT_IN_PAPER,
                          f"{lead} only (the table above has every model); {lead}'s smallest reliable n — "
                          + outcome_list(
                              {d: fmt(v["smallest_reliable_n"].get(lead)) for d, v in metrics.items()})
                          + " (left: success rate with its 95 % Wilson interval; right: median time to upright "
                          "among the seeds that succeeded, the marker's area growing with their number).")
    return metrics, lines


def segway_curve_section(cfg, sweep: Path, target: float, out: Path, dpi: int) -> tuple[dict, TaskRow, list[str]]:
    """A goal task against the training points K over seeds (system ``ablations.segway_curve_system``):
    metrics, the where-the-GP-helps row, the Markdown section (figure and CSV ``segway_goal_curve``)."""
    system = cfg.ablations.segway_curve_system
    curves = {m: curve_rows(o, "K") for m, o in sweep_outcomes(sweep, system, "k_", "segway_goal_curve").items()}
    least = {m: smallest_reliable_n(rows, target, "K") for m, rows in curves.items()}
    grid = sorted({r["K"] for rows in curves.values() for r in rows})
    seeds = _seeds(curves)
    row = TaskRow(f"{system}_smallest_k", f"{system} goal task: smallest K with ≥ {target:.0%} success at it and "
                  "every larger K of the grid", cells={m: fmt(least[m]) for m in curves},
                  score={m: (math.inf if least[m] is None else float(least[m])) for m in curves},
                  better="lower", runs=f"{len(seeds)} seeds per K (data, clustering, fit and closed loop each)")
    save(success_curve_figure(curves, target, "training points K", f"{system}: every goal from K clustered points",
                              x_key="K", time_label="median time to the last goal [s]"), out / "segway_goal_curve.png", dpi)
    write_plot_csv(out / "segway_goal_curve.csv", "K", grid, _rates(curves, "K", grid))
    models = list(curves)
    lines = [f"## {system}: the goal task against the number of training points", "",
             f"For each K in {grid} and each of {len(seeds)} seeds ({seeds[0]}–{seeds[-1]}): that seed's collected "
             "transitions (the collect stage with the seed's own noise, `+experiment=segway_goal_data`), clustered to "
             "K points, the fits (restarts seeded by the seed) and the closed-loop goal task (success: every goal "
             f"reached without a fall; `+experiment=segway_goal_curve`, `{sweep}`). A system report's K sweep is one "
             "run per K (seed 0); this is its spread over seeds.", "",
             "| K | " + " | ".join(f"{m}: success (95 % CI)" for m in models) + " | median time to the last goal [s] |",
             "|---|" + "---|" * (len(models) + 1)]
    for k in grid:
        times = ", ".join(f"{m} {fmt((_at(curves[m], 'K', k) or {}).get('median_time_s'))}" for m in models)
        lines.append(f"| {k} | " + " | ".join(_rate_cell(_at(curves[m], "K", k)) for m in models) + f" | {times} |")
    lines += figure_lines([("segway_goal_curve.png", "success against K")],
                          "Fig. 4 and its text: 180 points from 1000 transitions, one run.",
                          "the smallest K from which every larger K of the grid succeeds on ≥ "
                          f"{target:.0%} of the seeds — " + outcome_list({m: fmt(least[m]) for m in models})
                          + " (left: success rate with its 95 % Wilson interval; right: median time to the last goal "
                          "among the seeds that succeeded, the marker's area growing with their number)")
    metrics = {"system": system, "grid_K": grid, "seeds": seeds, "success_target": target, "curves": curves,
               "smallest_reliable_K": least}
    return metrics, row, lines


def _collected_meta(collect_root: Path, system: str, seed: int, dataset: str = "goals") -> dict:
    """The meta of the data a curve's jobs were fitted on (``collect_root/seed_<seed>``)."""
    return Transitions.read(Catalog(collect_root / f"seed_{seed}", Path("."), system).transitions(dataset)).meta


def beside_curve_section(cfg, reference: dict[str, list[dict]], other: dict[str, list[dict]], names: tuple[str, str],
                         labels: dict[str, str], target: float, out: Path, dpi: int, *, stem: str, heading: str,
                         intro: str, figure_alt: str, figure_title: str, legend_title: str,
                         dotted: str) -> tuple[dict, list[str]]:
    """A goal curve ``other`` ({model: rows by K}) set beside the goal curve ``reference`` at the K
    ``other`` ran: per curve (``names``: reference's, other's) its grid, rows and smallest reliable K;
    the figure and CSV ``<stem>``, and the Markdown section (``heading``, ``intro``, one table cell
    per model and K: reference / other, the curves named by ``labels``; ``other`` dotted)."""
    grid = sorted({r["K"] for rows in other.values() for r in rows})
    ref_name, other_name = names
    common = {ref_name: {m: [r for r in rows if r["K"] in grid] for m, rows in reference.items()}, other_name: other}
    metrics = {name: {"grid_K": grid, "curves": c,
                      "smallest_reliable_K": {m: smallest_reliable_n(rows, target, "K") for m, rows in c.items()}}
               for name, c in common.items()}
    models = [m for m in other if m in reference]
    series = {f"{m}, {labels[name]}": common[name][m] for m in models for name in common}
    styles = {f"{m}, {labels[name]}": {**model_style(m), **({"ls": ":", "marker": "s"} if name == other_name else {})}
              for m in models for name in common}
    save(success_curve_figure(series, target, "training points K", figure_title, x_key="K",
                              legend_title=legend_title, time_label="median time to the last goal [s]",
                              styles=styles), out / f"{stem}.png", dpi)
    write_plot_csv(out / f"{stem}.csv", "K", grid,
                   {f"{m}_{name}": col for name, c in common.items() for m, col in _rates(c, "K", grid).items()})
    lines = ["", heading, "", intro, "",
             "| K | " + " | ".join(f"{m}: {labels[ref_name]} / {labels[other_name]}" for m in models) + " |",
             "|---|" + "---|" * len(models)]
    for k in grid:
        lines.append(f"| {k} | " + " | ".join(f"{_rate_cell(_at(common[ref_name][m], 'K', k))} / "
                                               f"{_rate_cell(_at(common[other_name][m], 'K', k))}"
                                               for m in models) + " |")
    lines += figure_lines([(f"{stem}.png", figure_alt)], NOT_IN_PAPER,
                          f"the smallest K of {grid} from which every larger K of it succeeds on ≥ {target:.0%} of "
                          f"the seeds — {labels[ref_name]}: "
                          + outcome_list({m: fmt(metrics[ref_name]["smallest_reliable_K"][m]) for m in models})
                          + f"; {labels[other_name]}: "
                          + outcome_list({m: fmt(metrics[other_name]["smallest_reliable_K"][m]) for m in models})
                          + f" (dotted, squares: {dotted}).")
    return metrics, lines


def _seeds(curves: dict[str, list[dict]]) -> list[int]:
    """Every seed that any row of any model's curve ran."""
    return sorted({s for rows in curves.values() for r in rows for s in r["seeds"]})


def excitation_section(cfg, white: dict[str, list[dict]], sweep: Path, target: float, out: Path,
                       dpi: int) -> tuple[dict, list[str]]:
    """The goal curve on the designed excitation's data (``ablations.segway_excitation``,
    +experiment=segway_excitation_curve) beside the white-noise curve ``white`` of the same
    system, at the K both ran: metrics, figure, CSV ``segway_excitation`` and the Markdown section.
    Each curve is named by its exploration as its data's meta records it."""
    system = cfg.ablations.segway_curve_system
    correlated = {m: curve_rows(o, "K") for m, o in
                  sweep_outcomes(sweep, system, "k_", "segway_excitation_curve").items()}
    seeds = _seeds(correlated)
    explored = {"white": _collected_meta(Path(cfg.ablations.segway_curve) / "collect", system, seeds[0]),
                "correlated": _collected_meta(sweep / "collect", system, seeds[0])}
    labels = {name: (f"white σ {fmt(m['exploration_std'][0])}" if m.get("exploration_correlation_s") is None else
                     f"AR(1) σ {fmt(m['exploration_std'][0])}, τ {fmt(m['exploration_correlation_s'])} s")
              for name, m in explored.items()}
    intro = (f"The goal curve's chain on other data: per seed ({len(seeds)} seeds, {seeds[0]}–{seeds[-1]}) the "
             "nominal MPC drives the same goal sequence for the same steps, its exploration noise "
             f"{exploration_text(explored['correlated'])} (`+experiment=segway_excitation_data`, then "
             f"`+experiment=segway_excitation_curve`, `{sweep}`) instead of {exploration_text(explored['white'])}. "
             "Two settings change together (the noise's spectrum and its std: at the white curve's std the "
             "correlated noise made the nominal MPC fall while collecting). Both curves at the K the designed one "
             "ran:")
    both, lines = beside_curve_section(
        cfg, white, correlated, ("white", "correlated"), labels, target, out, dpi, stem="segway_excitation",
        heading=f"## {system}: a designed excitation for the minute of driving", intro=intro,
        figure_alt="success against K by exploration", figure_title=f"{system}: by exploration noise",
        legend_title="model, exploration", dotted="the designed excitation")
    metrics = {name: {"exploration": {k: explored[name].get(k) for k in ("exploration_std", "exploration_correlation_s")},
                      **both[name]} for name in both}
    return metrics, lines


def selection_section(cfg, clustered: dict[str, list[dict]], sweep: Path, target: float, out: Path,
                      dpi: int) -> tuple[dict, list[str]]:
    """The goal curve with its K training rows chosen by a pilot GP's posterior variance
    (``ablations.segway_selection``, +experiment=segway_selection_curve: the same collected data)
    beside the clustered curve, at the K both ran: metrics, figure, CSV ``segway_selection``, section."""
    system = cfg.ablations.segway_curve_system
    chosen = {m: curve_rows(o, "K") for m, o in sweep_outcomes(sweep, system, "k_", "segway_selection_curve").items()}
    seeds = _seeds(chosen)
    first = Catalog(_numbered(_numbered(sweep, "k_")[0][1], "seed_")[0][1], Path("."), system).clustered("goals")
    pilot = Transitions.read(first).meta["variance_pilot"]
    labels = {"clustered": "clustered", "variance": "by variance"}
    intro = (f"The goal curve's chain on the same data (per seed, {len(seeds)} seeds, {seeds[0]}–{seeds[-1]}, the very "
             "transitions the clustered curve was fitted from), with the K training rows chosen otherwise: "
             f"`cluster: variance` (`pipeline/variance_selection.py`) fits a pilot GP on the {pilot} rows the "
             "clustering keeps at that count, then takes rows one at a time where that GP's relative posterior "
             "variance, given the rows already taken, is largest (the greedy maximum-variance design; the first row "
             f"the one nearest the data's mean; `+experiment=segway_selection_curve`, `{sweep}`). The fits and the "
             "closed loops are the clustered curve's. Both curves at the K the selection ran:")
    return beside_curve_section(
        cfg, clustered, chosen, ("clustered", "variance"), labels, target, out, dpi, stem="segway_selection",
        heading=f"## {system}: the training rows chosen by the GP's variance", intro=intro,
        figure_alt="success against K by training-row choice", figure_title=f"{system}: by training-row choice",
        legend_title="model, rows", dotted="the rows chosen by variance")


def push_section(cfg, sweep: Path, target: float, out: Path, dpi: int) -> tuple[dict, TaskRow, list[str]]:
    """The push margin over seeds of system ``ablations.push_system``: metrics, the
    where-the-GP-helps row, the Markdown section (figure and CSV named ``<system>_push_margin``)."""
    system = cfg.ablations.push_system
    curves = {m: curve_rows(o, "impulse", timed=False) for m, o in push_outcomes(sweep, system).items()}
    largest = {m: largest_reliable_impulse(rows, target) for m, rows in curves.items()}
    impulses = sorted({r["impulse"] for rows in curves.values() for r in rows})
    seeds = _seeds(curves)
    runs = f"{len(seeds)} seeds per impulse (fit restarts and sensor noise each)"
    row = TaskRow(f"{system}_push_margin", f"{system}: largest impulse [N·s] up to which every impulse is "
                  f"survived on ≥ {target:.0%} of the seeds", cells={m: fmt(largest[m]) for m in curves},
                  score={m: (0.0 if largest[m] is None else float(largest[m])) for m in curves},
                  better="higher", runs=runs)
    name = f"{system}_push_margin"
    save(success_curve_figure(curves, target, "push impulse [N·s]", f"{system}: every push survived, over seeds",
                              x_key="impulse"), out / f"{name}.png", dpi)
    write_plot_csv(out / f"{name}.csv", "impulse_Ns", impulses, _rates(curves, "impulse", impulses))
    models = list(curves)
    lines = [f"## {system}: the push margin over seeds", "",
             f"For each of {len(seeds)} seeds ({seeds[0]}–{seeds[-1]}): the robustness model refitted on the same "
             f"data (restarts seeded by the seed), and each controller holding its position on `{system}`'s "
             f"robustness plant (`system.robustness.plant_args`) under its pushes at each impulse, read through a "
             f"new sensor-noise sequence (`{sweep}`). A seed counts as survived when its run survives every push.",
             "",
             "| impulse [N·s] | " + " | ".join(f"{m}: survived (95 % CI)" for m in models) + " |",
             "|---|" + "---|" * len(models)]
    for i in impulses:
        lines.append(f"| {i:g} | " + " | ".join(_rate_cell(_at(curves[m], "impulse", i)) for m in models) + " |")
    lines += figure_lines([(f"{name}.png", "push margin")],
                          "Figs. 6–7: one run per controller at one push strength; the nominal MPC falls, the "
                          "GP-MPC holds.",
                          f"the largest impulse up to which every impulse is survived on ≥ {target:.0%} of the seeds "
                          "— " + outcome_list({m: (f"{fmt(largest[m])} N·s" if largest[m] is not None else "none")
                                               for m in models})
                          + " (the fraction of seeds surviving every push, with its 95 % Wilson interval)")
    metrics = {"impulses": impulses, "seeds": seeds, "success_target": target, "curves": curves,
               "largest_reliable_impulse": largest}
    return metrics, row, lines
