"""Helpers shared by the system reports: reading closed loops, timing, output files."""

from __future__ import annotations

import logging
import math

import numpy as np
from omegaconf import OmegaConf

from pipeline import artifacts
from pipeline.config import GP_MODEL_NAMES
from pipeline.records import Rollout
from pipeline.recording import record_closed_loops, with_step_times
from pipeline.recording_scene import scene_for
from stages import factories

log = logging.getLogger(__name__)


def load_run(cfg, name: str) -> Rollout:
    """The ``evaluate`` rollout of model ``name``."""
    return Rollout.read(factories.catalog(cfg).rollout(name))


TIMING_NOTE = ("Controller step times are wall-clock figures of the machine that ran the loops: they live "
               "apart from the results, in `timing.md` / `timing.json` beside this report (written by each "
               "`dvc repro`, not committed, not compared), so that a reproduction leaves the committed "
               "reports unchanged. `make bench` measures the step under controlled conditions.")


def timing_metrics(cfg, name: str, period: float) -> dict | None:
    """Step-time percentiles of model ``name``'s closed loop (None when its sidecar is absent)."""
    path = factories.catalog(cfg).timing(name)
    if not path.exists():
        return None
    step_ms = 1e3 * artifacts.read_artifact(path, artifacts.STEP_TIMING).frame["step_s"].to_numpy()
    return {"p50_ms": float(np.percentile(step_ms, 50)), "p95_ms": float(np.percentile(step_ms, 95)),
            "p99_ms": float(np.percentile(step_ms, 99)), "max_ms": float(step_ms.max()),
            "steps_over_period": int(np.sum(step_ms > 1e3 * period))}


def write_timing(cfg, runs: dict) -> None:
    """timing.json and timing.md beside the report: this machine's step times (never committed)."""
    timing = {name: timing_metrics(cfg, name, run.period) for name, run in runs.items()}
    timing = {name: t for name, t in timing.items() if t is not None}
    lines = [f"# Controller step time: {cfg.system.name} (this machine, this run)", "",
             "| MPC model | p50 [ms] | p95 [ms] | p99 [ms] | max [ms] | steps over T |", "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {fmt(t['p50_ms'])} | {fmt(t['p95_ms'])} | {fmt(t['p99_ms'])} | {fmt(t['max_ms'])} | "
              f"{t['steps_over_period']} |" for name, t in timing.items()]
    out = factories.catalog(cfg).report_dir()
    artifacts.write_json_atomic(out / "timing.json", timing)
    artifacts.write_bytes_atomic(out / "timing.md", ("\n".join(lines) + "\n").encode())


def write_plot_csv(path, x_name: str, x_values, columns: dict[str, list]) -> None:
    """A wide CSV for ``dvc plots`` (x, then one column per series; blank where a series has no
    value), written atomically."""
    lines = [",".join([x_name, *columns])]
    for i, x in enumerate(x_values):
        cells = [_csv_cell(col[i]) if i < len(col) else "" for col in columns.values()]
        lines.append(",".join([_csv_cell(x), *cells]))
    artifacts.write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())


def _csv_cell(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    return repr(float(v)) if isinstance(v, (float, np.floating)) else str(v)


def one_step_error_csv(cfg, runs: dict) -> None:
    """reports/<system>/one_step_error.csv: per control step, each MPC model's one-step error."""
    if not runs:
        return
    longest = max(runs.values(), key=lambda r: len(r.t))
    write_plot_csv(factories.catalog(cfg).report_dir() / "one_step_error.csv", "t_s",
                   [float(t) for t in longest.t], {name: [float(e) for e in run.one_step_error]
                                                   for name, run in runs.items()})


def write_outputs(cfg, metrics: dict, markdown: str, runs: dict, headline: dict | None = None) -> None:
    """metrics.json, headline.json (the concise metrics DVC shows), report.md and
    one_step_error.csv under reports/<system>/, timing.md / timing.json beside them (untracked),
    and the (untracked) rerun recording."""
    catalog = factories.catalog(cfg)
    out = catalog.report_dir()
    one_step_error_csv(cfg, runs)
    if headline is not None:
        artifacts.write_json_atomic(out / "headline.json", headline)
    write_timing(cfg, runs)
    if cfg.report.rerun and runs:
        coords, rb = factories.coordinates(cfg), cfg.system.robustness
        pushed = {m: Rollout.read(catalog.pushed_rollout(m))  # the robustness experiment's pushed holds, where run
                  for m in (str(m).lower() for m in (rb.models if rb else [])) if catalog.pushed_rollout(m).exists()}
        timed = {m: with_step_times(run, catalog.timing(m)) for m, run in runs.items()}
        bands = {"closed_loop": plan_bands(cfg, runs, cfg.system.closed_loop.dataset)}
        if pushed:
            bands["pushes"] = plan_bands(cfg, pushed, rb.dataset)
        system = factories.plain(cfg.system)
        pushed_scene = None
        if pushed:  # the pushes ran on the robustness plant: system.plant_args updated by its plant_args
            pushed_scene = scene_for(system, coords.state_names, {**(system.get("plant_args") or {}),
                                                                 **factories.plain(rb.plant_args)})
        rrd = record_closed_loops(catalog.recording(), f"diffgp_{cfg.system.name}", timed, coords.state_names,
                                  coords.input_names, scene=scene_for(system, coords.state_names),
                                  pushed=pushed, bands=bands, pushed_scene=pushed_scene)
        log.info(f"report: rerun recording {rrd} (not tracked; open with `rerun {rrd}`)")
    artifacts.write_bytes_atomic(out / "config.yaml", settings_yaml(cfg).encode())
    artifacts.write_json_atomic(out / "metrics.json", metrics)
    artifacts.write_bytes_atomic(out / "report.md", markdown.encode())


def plan_bands(cfg, runs: dict, dataset: str) -> dict:
    """Per GP model of ``runs``: its predictive std propagated along every step's plan
    (:func:`pipeline.uncertainty.plan_std`), for the recording's ±2σ bands."""
    from pipeline.uncertainty import increment_variance, plan_std

    out = {}
    for model, run in runs.items():  # (a _tight controller: its GP's open-loop band, as every other's)
        if factories.base_model(model) not in GP_MODEL_NAMES or run.plan_x is None or not run.plan_x.size:
            continue
        path = factories.model_inputs(cfg, model, dataset)[0]
        if not path.exists():  # a rollout kept without its model (e.g. copied alone): no band, said once
            log.warning(f"report: no ±2σ band for {model} in the recording: {path} is missing")
            continue
        record = factories.read_gp_model(cfg, path)
        out[model] = plan_std(record.dynamics(), increment_variance(record), run.plan_x, run.plan_u)
    return out


def settings_yaml(cfg, folder: str | None = None) -> str:
    """The composed, resolved configuration the report in ``reports/<folder>`` (default: the
    system's) was generated from (``config.yaml`` beside it: the settings behind every number;
    the bench's settings are left out, they time nothing here)."""
    settings = {k: v for k, v in factories.plain(cfg).items() if k != "bench"}
    return (f"# The settings behind reports/{folder or cfg.system.name}: the composed config of "
            f"`python -m pipeline stage={cfg.stage.name} system={cfg.system.name}` (written by it; do not edit).\n"
            + OmegaConf.to_yaml(settings))


NOT_IN_PAPER = "no such figure (beyond the paper)."


def figure_lines(images: list[tuple[str, str]], paper: str, this_run: str) -> list[str]:
    """A figure block: the images on one line, then one caption paragraph saying what the paper
    showed (``paper``; :data:`NOT_IN_PAPER` for figures of our own) and what this run shows."""
    end = "" if this_run.endswith(".") else "."
    return ["", " ".join(f"![{alt}]({path})" for path, alt in images), "",
            f"*The paper:* {paper} *This run:* {this_run}{end}", ""]


def outcome_list(outcomes: dict[str, str]) -> str:
    """``{model: outcome}`` as one sentence fragment: 'gp: …; affine: …' (no final period)."""
    return "; ".join(f"{name}: {what}" for name, what in outcomes.items())


def fmt(v, spec=".3g") -> str:
    return "—" if v is None else (format(v, spec) if isinstance(v, float) else str(v))


def exploration_text(meta: dict) -> str:
    """How a ``method: mpc_task`` collection explored, from its data's meta: white noise or a
    stationary AR(1) (``exploration_correlation_s``), with its std per input."""
    std, tau = meta.get("exploration_std"), meta.get("exploration_correlation_s")
    if tau is None:
        return f"white Gaussian noise of std {std} per step"
    return (f"a stationary AR(1) of std {std} and correlation time {fmt(tau)} s "
            f"(`exploration_correlation_s`: its power below ~{fmt(1 / (2 * math.pi * tau))} Hz)")


def identical_series(rows: list[dict], x_key: str, fields: tuple[str, ...]) -> list[list[str]]:
    """The groups (two or more) of models whose rows agree in ``fields`` at every ``x_key``: the
    curves that lie on each other in a figure."""
    series: dict[str, list] = {}
    for r in sorted(rows, key=lambda r: r[x_key]):
        series.setdefault(r["model"], []).append((r[x_key], *(r[f] for f in fields)))
    groups: dict[tuple, list[str]] = {}
    for model, points in series.items():
        groups.setdefault(tuple(points), []).append(model)
    return [g for g in groups.values() if len(g) > 1]
