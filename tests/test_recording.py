"""Rerun recordings of closed loops (pipeline/recording.py): written from synthetic rollouts, read
back with rerun's own reader (``rerun.chunk.RrdReader``), and switched off by ``report.rerun=false``."""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
import rerun.chunk as rrc
from conftest import CONF_DIR, compose_config

from pipeline import artifacts
from pipeline.records import FELL, RAN_FULL, Rollout
from pipeline.recording import plan_ranges, record_closed_loops, status_codes
from pipeline.recording_scene import Scene, quat_zy, scene_for
from stages import factories, report_common

SEGWAY = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot")
SEGWAY_INPUTS = ("u_left", "u_right")
GOALS = np.array([[3.0, 0.0], [3.0, 3.0]])
SEGWAY_SCENE = Scene(body="wheeled", size={"r": 0.195, "L": 0.5}, position=("X", "Y"), goals=GOALS, goal_radius=1.0)
T = 0.05


def rollout(n: int, nx: int, nu: int, horizon: int = 5, seed: int = 0, meta: dict | None = None,
            fell: bool = False) -> Rollout:
    """A rollout of ``n`` steps with random-walk states, a QP failure at step 7 and goals reached
    at t = 0.5 s and 1.0 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    x = np.cumsum(rng.normal(0.0, 0.05, (n + 1, nx)), axis=0)
    status = ["solved"] * n
    status[7] = "max_iter"
    return Rollout(t=t, x=x[:-1], u=rng.normal(size=(n, nu)), x_next=x[1:],
                   x_pred_next=x[1:] + rng.normal(0, 0.01, (n, nx)), x_ref=rng.normal(size=(n, nx)),
                   goals_reached=(t >= 0.5).astype(int) + (t >= 1.0),
                   plan_x=x[:-1, None, :] + np.cumsum(rng.normal(0, 0.01, (n, horizon + 1, nx)), axis=1),
                   plan_u=rng.normal(size=(n, horizon, nu)), status=status, fell=fell, goals_total_reached=2,
                   stop_reason=FELL if fell else RAN_FULL, period=T, meta=meta or {})


def read_rrd(path):
    """{(entity path, static): {column: values}} of the recording store, and the file's stores."""
    reader = rrc.RrdReader(str(path))
    data = defaultdict(lambda: defaultdict(list))
    for chunk in reader.store().stream().collect().stream():
        if chunk.entity_path == "/__properties":
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            column = batch.column(name)
            temporal = pa.types.is_temporal(column.type)  # timelines as integer nanoseconds
            data[(chunk.entity_path, chunk.is_static)][name] += (column.cast(pa.int64()) if temporal
                                                                  else column).to_pylist()
    return data, reader


def blueprint_views(reader) -> dict[str, list[str]]:
    """{view class ('3D', 'TimeSeries', '2D', 'TextLog'): display names} of the file's blueprint,
    and under 'timeline' the time panel's timeline."""
    views = defaultdict(list)
    for chunk in reader.store(store=reader.blueprints()[0]).stream().collect().stream():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            for kind, name in zip(batch.column("ViewBlueprint:class_identifier").to_pylist(),
                                  batch.column("ViewBlueprint:display_name").to_pylist()):
                views[kind[0]].append(name[0])
        if "TimePanelBlueprint:timeline" in batch.schema.names:
            views["timeline"] += [t[0] for t in batch.column("TimePanelBlueprint:timeline").to_pylist()]
    return views


def seconds(column) -> np.ndarray:
    """Timeline ``t`` (nanoseconds) in seconds."""
    return np.asarray(column, dtype=np.float64) * 1e-9


def test_recording_round_trips_every_series_on_timeline_t(tmp_path):
    runs = {"gp": rollout(30, 7, 2, seed=1), "nominal": rollout(25, 7, 2, seed=2, fell=True)}
    pushed = {"gp": rollout(30, 7, 2, seed=3, meta={"push_times": [0.5], "impulse": 30.0})}
    path = record_closed_loops(tmp_path / "rec" / "closed_loop.rrd", "diffgp_test", runs, SEGWAY, SEGWAY_INPUTS,
                               scene=SEGWAY_SCENE, pushed=pushed)
    data, reader = read_rrd(path)
    assert [s.application_id for s in reader.recordings()] == ["diffgp_test"]
    assert len(reader.blueprints()) == 1  # the default layout travels with the recording
    views = blueprint_views(reader)
    assert views["3D"] == ["3D", "3D"] and views["TextLog"] == ["events", "events"]  # closed loop, pushes
    assert set(SEGWAY) | set(SEGWAY_INPUTS) | {"one-step error", "QP status"} <= set(views["TimeSeries"])
    assert {f"plan: {s}" for s in SEGWAY} == set(views["2D"]) and views["timeline"] == ["t"]

    for model, run in runs.items():
        base, n = f"/closed_loop/{model}", len(run.t)
        for i, s in enumerate(SEGWAY):
            measured = data[(f"{base}/state/{s}/measured", False)]
            assert len(measured["t"]) == n
            np.testing.assert_allclose(seconds(measured["t"]), run.t, atol=1e-9)
            np.testing.assert_array_equal(np.concatenate(measured["Scalars:scalars"]), run.x[:, i])
            reference = data[(f"{base}/state/{s}/reference", False)]
            np.testing.assert_array_equal(np.concatenate(reference["Scalars:scalars"]), run.x_ref[:, i])
            predicted = data[(f"{base}/state/{s}/predicted", False)]  # drawn at t + T, beside what it predicts
            np.testing.assert_allclose(seconds(predicted["t"]), run.t + T, atol=1e-9)
            np.testing.assert_array_equal(np.concatenate(predicted["Scalars:scalars"]), run.x_pred_next[:, i])
            assert data[(f"{base}/state/{s}/measured", True)]["SeriesLines:names"] == [[f"{model} {s}"]]
        for i, u in enumerate(SEGWAY_INPUTS):
            np.testing.assert_array_equal(np.concatenate(data[(f"{base}/input/{u}", False)]["Scalars:scalars"]),
                                          run.u[:, i])
        np.testing.assert_allclose(np.concatenate(data[(f"{base}/one_step_error", False)]["Scalars:scalars"]),
                                   run.one_step_error)
        np.testing.assert_array_equal(np.concatenate(data[(f"{base}/qp_status", False)]["Scalars:scalars"]),
                                      status_codes(run.status)[0])
        np.testing.assert_array_equal(np.concatenate(data[(f"{base}/goals_reached", False)]["Scalars:scalars"]),
                                      run.goals_reached)

        # the plan at each step over its horizon, and what followed, in the plan view's unit square
        lo, hi = plan_ranges(runs, 7)[5]
        planned = data[(f"{base}/plan/psi/planned", False)]["LineStrips2D:strips"]
        assert len(planned) == n
        strip = np.array(planned[3][0])
        np.testing.assert_allclose(strip[:, 0], np.linspace(0.0, 1.0, 6), atol=1e-6)
        np.testing.assert_allclose(strip[:, 1], (hi - run.plan_x[3, :, 5]) / (hi - lo), atol=1e-5)
        followed = np.array(data[(f"{base}/plan/psi/followed", False)]["LineStrips2D:strips"][n - 2][0])
        np.testing.assert_allclose(followed[:, 1], (hi - run.x[n - 2:, 5]) / (hi - lo), atol=1e-5)

        # events: the QP failure and recovery, goals, the stop
        text = [t for row in data[(f"{base}/events", False)]["TextLog:text"] for t in row]
        assert f"{model}: QP status: max_iter" in text and f"{model}: QP status: solved" in text
        if n > 20:
            assert f"{model}: goal 1 reached" in text and f"{model}: goal 2 reached" in text
        assert text[-1] == f"{model}: stop: {run.stop_reason}" + (" (fell)" if run.fell else "")

        # the robot: one pose per step at (X, Y, r), heading θ, pitch ψ; its path; its planned path
        world = f"/closed_loop/world/{model}"
        pose = data[(f"{world}/robot", False)]
        assert len(pose["t"]) == n
        np.testing.assert_allclose(np.concatenate(pose["Transform3D:translation"]),
                                   np.column_stack([run.x[:, 0], run.x[:, 1], np.full(n, 0.195)]), atol=1e-6)
        np.testing.assert_allclose(np.concatenate(pose["Transform3D:quaternion"]), quat_zy(run.x[:, 2], run.x[:, 5]),
                                   atol=1e-6)
        assert (f"{world}/robot/body", True) in data and (f"{world}/robot/wheels", True) in data
        path_xy = np.array(data[(f"{world}/path", True)]["LineStrips3D:strips"][0][0])
        np.testing.assert_allclose(path_xy[:, :2], run.x[:, :2], atol=1e-6)
        plan_xy = np.array(data[(f"{world}/plan", False)]["LineStrips3D:strips"][4][0])
        np.testing.assert_allclose(plan_xy[:, :2], run.plan_x[4][:, :2], atol=1e-6)

    goals = np.array(data[("/closed_loop/world/goals", True)]["Points3D:positions"][0])
    np.testing.assert_allclose(goals[:, :2], GOALS)
    assert data[("/closed_loop/world/goals", True)]["Points3D:labels"] == [["goal 1", "goal 2"]]

    # the pushed holds: their own group, the push as an event and an arrow at the push time
    run = pushed["gp"]
    assert ("/pushes/world/goals", True) not in data
    assert len(data[("/pushes/gp/state/psi/measured", False)]["t"]) == 30
    text = [t for row in data[("/pushes/gp/events", False)]["TextLog:text"] for t in row]
    assert "gp: push 30 N·s" in text
    arrow = data[("/pushes/world/gp/push", False)]
    assert sorted(seconds(arrow["t"]).tolist()) == [0.5, 1.0]  # drawn at the push, cleared 0.5 s later
    assert len(arrow["Arrows3D:vectors"]) == 1 and any(k.startswith("Clear:") for k in arrow)
    heading = np.array([np.cos(run.x[10, 2]), np.sin(run.x[10, 2]), 0.0])  # step 10 is t = 0.5 s
    np.testing.assert_allclose(arrow["Arrows3D:vectors"][0][0], 0.02 * 30.0 * heading, atol=1e-6)


@pytest.mark.parametrize("yaw, pitch", [(0.0, 0.3), (1.2, 0.3), (-2.0, -0.4), (0.7, 0.0)])
def test_body_pose_is_yaw_then_pitch(yaw, pitch):
    """R = R_z(θ) R_y(ψ): the body's up axis leans forward along the heading by ψ."""
    qx, qy, qz, qw = quat_zy(np.array([yaw]), np.array([pitch]))[0]
    up = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx**2 + qy**2)])  # R e_z
    np.testing.assert_allclose(up, [np.cos(yaw) * np.sin(pitch), np.sin(yaw) * np.sin(pitch), np.cos(pitch)],
                               atol=1e-12)


@pytest.mark.parametrize("body, states, inputs", [("pivot_rod", ("theta", "theta_dot"), ("u",)),
                                                   ("cart_rod", ("p", "p_dot", "theta", "theta_dot"), ("F",))])
def test_rod_bodies(tmp_path, body, states, inputs):
    """The pendulum's rod on a fixed pivot; the cart-pole's cart on its rail, and its rod."""
    runs = {"gp": rollout(12, len(states), 1), "true": rollout(12, len(states), 1, seed=4)}
    path = record_closed_loops(tmp_path / "r.rrd", "diffgp_test", runs, states, inputs,
                               scene=Scene(body=body, size={"l": 0.5}))
    data, _ = read_rrd(path)
    theta = states.index("theta")
    for k, (model, run) in enumerate(runs.items()):
        world = f"/closed_loop/world/{model}/robot"
        rod = data[(f"{world}/rod", False)]
        np.testing.assert_allclose(np.concatenate(rod["Transform3D:quaternion"]),
                                   quat_zy(np.zeros(12), run.x[:, theta]), atol=1e-6)
        if body == "cart_rod":  # the cart at (p, k·1 m, 0)
            np.testing.assert_allclose(np.concatenate(data[(world, False)]["Transform3D:translation"])[:, [0, 1]],
                                       np.column_stack([run.x[:, 0], np.full(12, float(k))]), atol=1e-6)
    assert not any(e.startswith("/closed_loop/world/goals") for e, _ in data)  # no goals in a hold task


def test_a_robot_without_body_or_position_gets_no_3d_view(tmp_path):
    path = record_closed_loops(tmp_path / "r.rrd", "diffgp_test", {"gp": rollout(12, 3, 1)}, ("a", "b", "c"), ("u",))
    data, reader = read_rrd(path)
    assert blueprint_views(reader)["3D"] == [] and not any("/world/" in e for e, _ in data)
    assert len(data[("/closed_loop/gp/state/c/measured", False)]["t"]) == 12


def test_scene_from_each_system_config():
    """Every system under conf/system/ gets the body its states allow (the file names none)."""
    scenes, states = {}, {}
    for system in sorted(p.stem for p in (CONF_DIR / "system").glob("*.yaml")):
        with compose_config([f"system={system}"]) as cfg:
            states[system] = factories.coordinates(cfg).state_names
            scenes[system] = scene_for(factories.plain(cfg.system), states[system])
    assert scenes["pendulum"] == Scene(body="pivot_rod", size={"l": 0.5})
    sim = scenes["segway_sim"]
    assert sim.body == "wheeled" and sim.position == ("X", "Y") and sim.size == {"r": 0.195, "L": 0.5}
    assert sim.goals.shape == (5, 2) and sim.goal_radius == 1.0
    np.testing.assert_array_equal(scenes["segway_hw"].goals, [[3.0, 0.0]])
    carts = [s for s in scenes if "p" in states[s]]
    assert carts and all(scenes[s].body == "cart_rod" and scenes[s].size == {"l": 0.5} for s in carts)
    assert scene_for({"params": {"r": 0.2}}, SEGWAY) == Scene(position=("X", "Y"))  # no track L: no body
    with pytest.raises(ValueError, match="body 'robot'"):
        Scene(body="robot")


def test_recording_a_long_segway_run_takes_seconds(tmp_path):
    """Four models × 60 s at 20 Hz with a 40-step horizon: what a report records."""
    runs = {m: rollout(1200, 7, 2, horizon=40, seed=k) for k, m in enumerate(("gp", "gp_affine", "affine", "nominal"))}
    start = time.perf_counter()
    record_closed_loops(tmp_path / "r.rrd", "diffgp_test", runs, SEGWAY, SEGWAY_INPUTS, scene=SEGWAY_SCENE)
    assert time.perf_counter() - start < 20.0  # about 2 s on the 2-core reference machine


@pytest.mark.parametrize("rerun", [False, True])
def test_report_rerun_switch(tmp_path, rerun):
    with compose_config(["system=pendulum", f"paths.data={tmp_path}/data", f"paths.reports={tmp_path}/reports",
                         f"report.rerun={str(rerun).lower()}"]) as cfg:
        catalog = factories.catalog(cfg)
        catalog.report_dir().mkdir(parents=True, exist_ok=True)
        step_s = np.linspace(1e-3, 2e-3, 12)  # the evaluate stage's timing sidecar, beside the rollout
        artifacts.write_artifact(catalog.timing("gp"), pl.DataFrame({"step": np.arange(12), "linearize_s": step_s / 4,
                                                                     "solve_s": step_s / 2, "step_s": step_s}),
                                 artifacts.STEP_TIMING, config={})
        report_common.write_outputs(cfg, {}, "# report\n", {"gp": rollout(12, 2, 1)})
        rrd = catalog.recording()
    assert (tmp_path / "reports" / "pendulum" / "report.md").is_file()
    assert rrd.is_file() == rerun
    if rerun:
        data, _ = read_rrd(rrd)
        assert len(data[("/closed_loop/gp/state/theta/measured", False)]["t"]) == 12
        assert ("/closed_loop/world/gp/robot/rod", False) in data
        np.testing.assert_allclose(np.concatenate(data[("/closed_loop/gp/timing/step_ms", False)]["Scalars:scalars"]),
                                   1e3 * step_s)


def test_report_records_the_pushed_holds(tmp_path):
    """segway_hw: the robustness experiment's pushed rollouts go in the same recording, group ``pushes``."""
    with compose_config(["system=segway_hw", f"paths.data={tmp_path}/data", f"paths.reports={tmp_path}/reports"]) as cfg:
        catalog = factories.catalog(cfg)
        catalog.report_dir().mkdir(parents=True, exist_ok=True)
        pushed_model = str(cfg.system.robustness.models[0]).lower()
        rollout(30, 7, 2, seed=5).write(catalog.pushed_rollout(pushed_model), config={},
                                        meta={"push_times": [0.5], "impulse": 30.0})
        report_common.write_outputs(cfg, {}, "# report\n", {"gp": rollout(30, 7, 2)})
        data, reader = read_rrd(catalog.recording())
    assert len(data[(f"/pushes/{pushed_model}/state/psi/measured", False)]["t"]) == 30
    assert "3D" in blueprint_views(reader) and (f"/pushes/world/{pushed_model}/push", False) in data
    assert len(data[("/closed_loop/world/goals", True)]["Points3D:positions"][0]) == 1  # segway_hw's one goal
