"""Rerun recordings of closed-loop runs (``.rrd`` files to open with ``rerun file.rrd``).

One recording holds groups of runs (``closed_loop``: the evaluate task; ``pushes``: the pushed
holds of the robustness experiment), each a dict ``{model: Rollout}``. On the duration timeline
``t`` [s], per group ``G`` and model ``m``:

- ``G/m/state/<s>/measured``, ``…/reference`` (x_ref) and ``…/predicted`` (the plan's first
  predicted state x_pred_next, drawn at t + T beside the state it predicts), for every state ``s``;
- ``G/m/input/<u>``, ``G/m/one_step_error`` (‖x_pred_next − x_next‖₂), ``G/m/qp_status`` (0 =
  ``solved``, k > 0: the k-th other status met, named in the event log), ``G/m/goals_reached``;
  ``G/m/timing/{linearize,solve,step}_ms`` where the rollout carries its wall-clock times (a
  rollout read back gets them from its sidecar: :func:`with_step_times`);
- ``G/m/plan/<s>/planned`` and ``…/followed``: at each step, the MPC's planned trajectory of ``s``
  over the horizon τ = 0 … N·T and the measured one that followed, as 2D line strips in the unit
  square (x = τ / N·T, y = the value scaled by the state's range over the group; a 2D view keeps
  one scale for both axes, so raw (t, value) strips would be flat lines); for a GP model,
  ``…/band``: the plan ± 2σ of the GP's uncertainty propagated along it
  (:mod:`pipeline.uncertainty`);
- ``G/m/events``: a text log of QP status changes, goals reached, pushes and the stop reason;
- ``G/world/…``: the 3D scene (:mod:`pipeline.recording_scene`): the robot from its URDF (geometry
  under ``robot_G_m``), its base pose and joints moved by the state, the XY path and each step's
  planned XY path, the goals, the pushes as arrows.

A blueprint (the default layout) opens on the 3D view and the event log beside the states'
time series, one tab per group. Everything is sent as columns (one ``send_columns`` per entity),
so a 60 s, four-model run records in about a second. Bytes differ between runs (recording ids):
nothing in the DAG depends on the file.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline import artifacts
from pipeline.records import Rollout
from pipeline.recording_scene import Scene, log_goals, log_robot, push_times, urdf_entity

COLORS = [[31, 119, 180], [214, 39, 40], [44, 160, 44], [148, 103, 189], [255, 127, 14], [23, 190, 207]]
REFERENCE_COLOR = [150, 150, 150]


def record_closed_loops(path: Path, app_id: str, runs: dict, state_names, input_names, scene: Scene | None = None,
                        pushed: dict | None = None, bands: dict | None = None,
                        pushed_scene: Scene | None = None) -> Path:
    """Write ``runs`` (group ``closed_loop``, drawn in ``scene``) and ``pushed`` (group ``pushes``, if
    any, in ``pushed_scene``, default ``scene``: its robot as the robustness plant builds it) to
    ``path`` (complete or not at all: written beside it, then renamed); ``bands[group][model]``: the
    GP's predictive std along each step's plan (n, N + 1, nx), :func:`pipeline.uncertainty.plan_std`),
    drawn as the plan ± 2σ."""
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = scene or Scene()
    groups = {"closed_loop": runs, **({"pushes": pushed} if pushed else {})}
    scenes = {"closed_loop": scene, "pushes": pushed_scene or scene}
    partial = path.with_name(path.name + ".partial")
    rec = rr.RecordingStream(app_id)
    rec.save(str(partial), default_blueprint=blueprint(groups, state_names, input_names, scene))
    try:
        for group, group_runs in groups.items():
            world = f"{group}/world"
            rec.log(world, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            if group == "closed_loop":  # the goals are the evaluate task's; a pushed run holds its start
                log_goals(rec, world, scene)
            ranges = plan_ranges(group_runs, len(state_names))
            for k, (model, run) in enumerate(group_runs.items()):
                color = COLORS[k % len(COLORS)]
                _log_series(rec, f"{group}/{model}", model, run, state_names, input_names, color)
                _log_plans(rec, f"{group}/{model}", run, state_names, color, ranges,
                           ((bands or {}).get(group) or {}).get(model))
                log_robot(rec, group, model, k, run, state_names, scenes[group], color,
                          rr.TimeColumn("t", duration=run.t))
            planned = [r for r in group_runs.values() if r.plan_x is not None and r.plan_x.size]
            if planned:
                _log_plan_axes(rec, group, state_names, ranges, (planned[0].plan_x.shape[1] - 1) * _period(planned[0]))
        rec.flush()
    except BaseException:
        rec.disconnect()
        partial.unlink(missing_ok=True)
        raise
    rec.disconnect()
    os.replace(partial, path)
    return path


def with_step_times(run: Rollout, timing: Path) -> Rollout:
    """``run`` with the wall-clock times of its sidecar ``timing`` (``Catalog.timing``; a rollout
    read back has none), where the sidecar exists and has one row per step; else ``run``."""
    if run.step_s is not None or not timing.is_file():
        return run
    frame = artifacts.read_artifact(timing, artifacts.STEP_TIMING).frame
    if len(frame) != len(run.t):
        return run
    return replace(run, **{c: frame[c].to_numpy() for c in ("linearize_s", "solve_s", "step_s")})


def _scalars(rec, entity: str, times, values, name: str, color, points: bool = False) -> None:
    rec.send_columns(entity, indexes=[rr.TimeColumn("t", duration=np.asarray(times, dtype=np.float64))],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)), strict=True)
    style = (rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[2.0]) if points
             else rr.SeriesLines(names=[name], colors=[color]))
    rec.log(entity, style, static=True)


def _period(run) -> float:
    """The hold period T [s] (from the steps' times where the rollout does not name it)."""
    return float(run.period) if run.period else (float(run.t[1] - run.t[0]) if len(run.t) > 1 else 1.0)


def status_codes(status) -> tuple[np.ndarray, list[str]]:
    """Per-step codes of the QP statuses (0 for ``solved``, then 1, 2, … in order of first
    appearance) and the statuses in code order."""
    names = ["solved"] + [s for s in dict.fromkeys(status) if s != "solved"]
    code = {s: i for i, s in enumerate(names)}
    return np.array([code[s] for s in status], dtype=np.float64), names


def events(run) -> list[tuple[float, str, str]]:
    """(time [s], level, text) of the run's events: QP status changes, goals reached, pushes, the stop."""
    out, previous = [], "solved"
    for t, s in zip(run.t, run.status):
        if s != previous:
            out.append((float(t), rr.TextLogLevel.INFO if s == "solved" else rr.TextLogLevel.WARN, f"QP status: {s}"))
            previous = s
    reached = np.asarray(run.goals_reached)
    for k in np.flatnonzero(np.diff(reached) > 0) + 1:
        out.append((float(run.t[k]), rr.TextLogLevel.INFO, f"goal {int(reached[k])} reached"))
    impulse = (run.meta or {}).get("impulse")
    out += [(tp, rr.TextLogLevel.WARN, f"push {impulse:g} N·s" if impulse is not None else "push")
            for tp in push_times(run)]
    end = float(run.t[-1]) if len(run.t) else 0.0
    out.append((end, rr.TextLogLevel.ERROR if run.fell else rr.TextLogLevel.INFO,
                f"stop: {run.stop_reason}" + (" (fell)" if run.fell else "")))
    return sorted(out, key=lambda e: e[0])


def plan_ranges(runs: dict, nx: int) -> np.ndarray:
    """(nx, 2): per state, the [min, max] of the measured and planned values over ``runs``."""
    values = [np.concatenate([r.x.reshape(-1, nx), r.plan_x.reshape(-1, nx)]) if r.plan_x is not None else r.x
              for r in runs.values()]
    v = np.concatenate(values) if values else np.zeros((1, nx))
    lo, hi = np.nanmin(v, axis=0), np.nanmax(v, axis=0)
    return np.column_stack([lo, np.where(hi > lo, hi, lo + 1.0)])


def _log_plans(rec, base: str, run, state_names, color, ranges: np.ndarray, std: np.ndarray | None = None) -> None:
    """Per step and state, the plan over the horizon and what followed, in the unit square:
    x = τ / (N T), y = (hi − value) / (hi − lo) with [lo, hi] = ``ranges`` (legible in a 2D view,
    whose axes share one scale and whose y points down); with ``std`` (n, N + 1, nx), the plan
    ± 2σ as two thin strips (``…/band``)."""
    if run.plan_x is None or not run.plan_x.size:
        return
    n, m = run.plan_x.shape[:2]
    frac = np.arange(m) / max(m - 1, 1)
    index = [rr.TimeColumn("t", duration=np.asarray(run.t, dtype=np.float64))]
    for i, s in enumerate(state_names):
        lo, hi = ranges[i]
        planned = np.stack([np.broadcast_to(frac, (n, m)), (hi - run.plan_x[:, :, i]) / (hi - lo)], axis=2)
        rec.send_columns(f"{base}/plan/{s}/planned", indexes=index, strict=True,
                         columns=rr.LineStrips2D.columns(strips=list(planned)).partition(np.ones(n, dtype=int)))
        rec.log(f"{base}/plan/{s}/planned", rr.LineStrips2D.from_fields(colors=[color], radii=-1.5), static=True)
        if std is not None:
            band = [np.column_stack([frac, (hi - (run.plan_x[k, :, i] + sign * 2.0 * std[k, :, i])) / (hi - lo)])
                    for k in range(n) for sign in (1.0, -1.0)]
            rec.send_columns(f"{base}/plan/{s}/band", indexes=index, strict=True,
                             columns=rr.LineStrips2D.columns(strips=band).partition(np.full(n, 2, dtype=int)))
            rec.log(f"{base}/plan/{s}/band", rr.LineStrips2D.from_fields(colors=[[*color, 110]], radii=-0.75),
                    static=True)
        y = (hi - run.x[:, i]) / (hi - lo)
        followed = [np.column_stack([frac[:len(y) - k], y[k:k + m]]) for k in range(n)]
        rec.send_columns(f"{base}/plan/{s}/followed", indexes=index, strict=True,
                         columns=rr.LineStrips2D.columns(strips=followed).partition(np.ones(n, dtype=int)))
        rec.log(f"{base}/plan/{s}/followed", rr.LineStrips2D.from_fields(colors=[REFERENCE_COLOR], radii=-1.0),
                static=True)


def _log_plan_axes(rec, group: str, state_names, ranges: np.ndarray, horizon_s: float) -> None:
    """The unit square of each state's plan view, labelled with what its sides stand for."""
    box = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]
    for i, s in enumerate(state_names):
        label = f"{s}: {ranges[i, 1]:.3g} (top) to {ranges[i, 0]:.3g} (bottom); τ: 0 to {horizon_s:.3g} s"
        rec.log(f"{group}/plan_axes/{s}", rr.LineStrips2D([box], colors=[REFERENCE_COLOR], radii=-0.5, labels=[label]),
                static=True)


def _log_series(rec, base: str, model: str, run, state_names, input_names, color) -> None:
    t, period = np.asarray(run.t, dtype=np.float64), _period(run)
    for i, s in enumerate(state_names):
        _scalars(rec, f"{base}/state/{s}/measured", t, run.x[:, i], f"{model} {s}", color)
        _scalars(rec, f"{base}/state/{s}/reference", t, run.x_ref[:, i], f"{model} {s} reference", REFERENCE_COLOR)
        _scalars(rec, f"{base}/state/{s}/predicted", t + period, run.x_pred_next[:, i], f"{model} {s} predicted",
                 color, points=True)
    for i, u in enumerate(input_names):
        _scalars(rec, f"{base}/input/{u}", t, run.u[:, i], f"{model} {u}", color)
    _scalars(rec, f"{base}/one_step_error", t, run.one_step_error, f"{model} one-step error", color)
    codes, _ = status_codes(run.status)
    _scalars(rec, f"{base}/qp_status", t, codes, f"{model} QP status (0 = solved)", color, points=True)
    _scalars(rec, f"{base}/goals_reached", t, run.goals_reached, f"{model} goals reached", color)
    for part in ("linearize", "solve", "step"):
        seconds = getattr(run, f"{part}_s")
        if seconds is not None:
            _scalars(rec, f"{base}/timing/{part}_ms", t, 1e3 * np.asarray(seconds), f"{model} {part} [ms]", color)
    ev = events(run)
    rec.send_columns(f"{base}/events", indexes=[rr.TimeColumn("t", duration=[e[0] for e in ev])], strict=True,
                     columns=rr.TextLog.columns(text=[f"{model}: {e[2]}" for e in ev], level=[e[1] for e in ev]))


def blueprint(groups: dict, state_names, input_names, scene: Scene) -> rrb.Blueprint:
    """One tab per group: the 3D world and the event log on the left; on the right, tabs of time
    series (every state with all models overlaid, with reference and prediction; the inputs, the
    one-step error, the QP status and the controller's time) and of the plans (one 2D view per
    state). The time panel opens on timeline ``t``. Without a robot or a position (``scene``), no 3D view."""
    tabs = []
    for group, runs in groups.items():
        models = list(runs)

        def series(name: str, leaf: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(name=name, origin=group, contents=[f"+ /{group}/{m}/{leaf}/**" for m in models])

        states = rrb.Grid(*[series(s, f"state/{s}") for s in state_names], name="states")
        inputs = rrb.Grid(*[series(u, f"input/{u}") for u in input_names],
                          series("one-step error", "one_step_error"), series("QP status", "qp_status"),
                          series("controller time [ms]", "timing"),
                          name="inputs, error, QP")
        plans = rrb.Grid(*[rrb.Spatial2DView(name=f"plan: {s}", origin=group,
                                             contents=[f"+ /{group}/plan_axes/{s}",
                                                       *(f"+ /{group}/{m}/plan/{s}/**" for m in models)])
                           for s in state_names], name="plans")
        log_view = rrb.TextLogView(name="events", origin=group, contents=[f"+ /{group}/{m}/events" for m in models])
        world = rrb.Spatial3DView(name="3D", origin=f"{group}/world",
                                  contents=["+ $origin/**", *(f"+ /{urdf_entity(group, m)}/**" for m in models)])
        left = rrb.Vertical(world, log_view, row_shares=[3, 1]) if scene.has_3d else log_view
        tabs.append(rrb.Horizontal(left, rrb.Tabs(states, inputs, plans), column_shares=[2, 3], name=group))
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="expanded", timeline="t"))
