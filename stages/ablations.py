"""ablations: the sweeps over seeds, summarised in reports/ablations/ (report.md, metrics.json,
headline.json, a figure and a CSV for `dvc plots`).

Today one curve: the pendulum swing-up's success rate against the number of random actuated
samples n (``ablations.pendulum_curve``: the multirun of ``+experiment=pendulum_data_curve``,
one folder per n and seed, ``n_<n>/seed_<seed>/``). Per model and n: the successes over the
seeds, the rate with its 95 % Wilson interval (:func:`pipeline.metrics.wilson_interval`) and the
median time to upright among the successes; per model, the smallest n of the grid from which
every larger n succeeds at least ``ablations.success_target`` of the time.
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
from pipeline.metrics import wilson_interval
from pipeline.records import Rollout
from stages.report_common import figure_lines, fmt, outcome_list, settings_yaml, write_plot_csv
from stages.report_models import LEARNED, TaskRow, comparison_section, headline

log = logging.getLogger(__name__)

_JOB = re.compile(r"n_(\d+)")
_SEED = re.compile(r"seed_(\d+)")


def sweep_outcomes(sweep: Path, system: str) -> dict[str, dict[int, list[tuple[int, bool, float | None]]]]:
    """``{model: {n: [(seed, success, time to target), ...]}}`` of every finished job under
    ``sweep`` (``n_<n>/seed_<seed>/``); a job whose rollouts are missing is an error naming it."""
    out: dict[str, dict[int, list]] = {}
    n_dirs = sorted((p for p in sweep.glob("n_*") if _JOB.fullmatch(p.name)), key=lambda p: int(p.name[2:]))
    if not n_dirs:
        raise ArtifactError(f"{sweep}: no n_<n>/ job folders (run `python -m pipeline +experiment=pendulum_data_curve`)")
    for n_dir in n_dirs:
        for seed_dir in sorted((p for p in n_dir.glob("seed_*") if _SEED.fullmatch(p.name)),
                               key=lambda p: int(p.name[5:])):
            job = Catalog(seed_dir, Path("."), system)
            found = [m for m in LEARNED if job.rollout(m).exists()]
            if not found:
                raise ArtifactError(f"{seed_dir}: no closed-loop rollout (an unfinished job?)")
            for model in found:
                meta = Rollout.read(job.rollout(model)).meta
                if "success" not in meta:
                    raise ArtifactError(f"{job.rollout(model)}: the rollout records no task outcome ('success')")
                out.setdefault(model, {}).setdefault(int(n_dir.name[2:]), []).append(
                    (int(seed_dir.name[5:]), bool(meta["success"]), meta.get("time_to_target_s")))
    return out


def curve_rows(outcomes: dict[int, list[tuple[int, bool, float | None]]]) -> list[dict]:
    """Per n: trials, successes, rate, its Wilson 95 % interval, the median time among successes."""
    rows = []
    for n in sorted(outcomes):
        runs = outcomes[n]
        ok = [t for _, success, t in runs if success]
        rows.append({"n": n, "trials": len(runs), "successes": len(ok), "rate": len(ok) / len(runs),
                     "wilson_95": list(wilson_interval(len(ok), len(runs))),
                     "median_time_s": float(np.median(ok)) if ok else None,
                     "seeds": sorted(seed for seed, _, _ in runs)})
    return rows


def smallest_reliable_n(rows: list[dict], target: float) -> int | None:
    """The smallest n of the grid from which every larger n succeeds at least ``target`` of the time."""
    best = None
    for row in reversed(rows):
        if row["rate"] < target:
            break
        best = row["n"]
    return best


def run(cfg) -> None:
    ab = cfg.ablations
    out = Path(cfg.paths.reports) / "ablations"
    curves = {m: curve_rows(o) for m, o in sweep_outcomes(Path(ab.pendulum_curve), cfg.system.name).items()}
    target = float(ab.success_target)
    least = {m: smallest_reliable_n(rows, target) for m, rows in curves.items()}
    grid = sorted({r["n"] for rows in curves.values() for r in rows})
    seeds = sorted({s for rows in curves.values() for r in rows for s in r["seeds"]})
    runs = f"{len(seeds)} seeds per n (data, fit and closed loop each)"
    row = TaskRow("pendulum_smallest_n", f"pendulum swing-up: smallest n with ≥ {target:.0%} success at it and "
                  "every larger n of the grid", cells={m: fmt(least[m]) for m in curves},
                  score={m: (math.inf if least[m] is None else float(least[m])) for m in curves},
                  better="lower", runs=runs)
    comparison, section = comparison_section([row], list(curves), cfg)
    metrics = {"pendulum_swingup_vs_n": {"grid_n": grid, "seeds": seeds, "success_target": target,
                                         "curves": curves, "smallest_reliable_n": least},
               "where_gp_helps": comparison}
    dpi = cfg.report.dpi
    success_curve_figure(out / "pendulum_data_curve.png", curves, target, "random actuated samples n",
                         "Pendulum swing-up from (−π, 0), |u| ≤ 0.6", dpi)
    write_plot_csv(out / "pendulum_data_curve.csv", "n", grid,
                   {m: [next((r["rate"] for r in rows if r["n"] == n), None) for n in grid] for m, rows in curves.items()})
    artifacts.write_json_atomic(out / "metrics.json", metrics)
    artifacts.write_json_atomic(out / "headline.json", headline([row]))
    artifacts.write_bytes_atomic(out / "config.yaml", settings_yaml(cfg, "ablations").encode())
    artifacts.write_bytes_atomic(out / "report.md", render_markdown(curves, least, grid, seeds, target, section).encode())
    log.info(f"ablations: pendulum swing-up vs n over {len(seeds)} seeds: smallest reliable n "
             + ", ".join(f"{m}: {least[m]}" for m in curves) + f" -> {out}")


def render_markdown(curves, least, grid, seeds, target, comparison) -> str:
    models = list(curves)
    lines = ["# Ablations: results over seeds", "",
             "Generated by `python -m pipeline stage=ablations` (run by `dvc repro`) from the multiruns named "
             "below; do not edit. Each point is a rate over independent seeds, with its 95 % Wilson interval.", "",
             *comparison,
             "## Pendulum swing-up against the number of samples", "",
             f"For each n in {grid} and each of {len(seeds)} seeds ({seeds[0]}–{seeds[-1]}): n random actuated "
             "transitions (x, u ~ uniform, T = 0.05 s, new data per seed), the fits (restarts seeded by the seed) "
             "and the swing-up from (−π, 0) with |u| ≤ 0.6, as in the paper's Fig. 3 "
             "(`+experiment=pendulum_data_curve`, the reduced grid CI runs; the full grid is one command, in "
             "the experiment's header).", "",
             "| n | " + " | ".join(f"{m}: success (95 % CI)" for m in models) + " | " +
             " | ".join(f"{m}: median time [s]" for m in models) + " |",
             "|---|" + "---|" * (2 * len(models))]
    for n in grid:
        rows = {m: next((r for r in curves[m] if r["n"] == n), None) for m in models}
        rate = [f"{r['successes']}/{r['trials']} ({r['wilson_95'][0]:.2f}–{r['wilson_95'][1]:.2f})" if r else "—"
                for r in rows.values()]
        time = [fmt(r["median_time_s"]) if r else "—" for r in rows.values()]
        lines.append(f"| {n} | " + " | ".join(rate) + " | " + " | ".join(time) + " |")
    lines += figure_lines([("pendulum_data_curve.png", "success against n")],
                          "Fig. 3 shows one swing-up from 34 samples; no curve over data counts or seeds "
                          "(beyond the paper).",
                          f"the smallest n from which every larger n of the grid succeeds on ≥ {target:.0%} of the "
                          "seeds — " + outcome_list({m: fmt(least[m]) for m in models})
                          + " (left: the success rate with its 95 % Wilson interval; right: the median time to "
                          "upright among the seeds that succeeded).")
    return "\n".join(lines) + "\n"
