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
from pipeline.errors import ConfigError
from pipeline.recording import plan_ranges, record_closed_loops, status_codes
from pipeline.recording_scene import Scene, scene_for, urdf_entity
from pipeline.robot_description import quat_zyx, robot_for
from stages import factories, report_common

SEGWAY = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot")
SEGWAY_INPUTS = ("u_left", "u_right")
GOALS = np.array([[3.0, 0.0], [3.0, 3.0]])


def system_config(system: str) -> dict:
    with compose_config([f"system={system}"]) as cfg:
        return factories.plain(cfg.system)


SEGWAY_SYSTEM = system_config("segway_sim")
SEGWAY_SCENE = Scene(robot=robot_for(SEGWAY_SYSTEM, SEGWAY), position=("X", "Y"), goals=GOALS, goal_radius=1.0)
T = 0.05
R, L = SEGWAY_SYSTEM["params"]["r"], SEGWAY_SYSTEM["params"]["L"]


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

        # the robot from its URDF: the body box and the wheel discs, filed under robot_<group>_<model>,
        # in frames of its own; per step the body frame at (X, Y, r), heading θ, pitch ψ, and the wheels'
        # joint transforms; its path; its planned path
        geometry = f"/{urdf_entity('closed_loop', model)}/segway/visual_geometries"
        assert data[(f"{geometry}/body/visual_0", True)]["CoordinateFrame:frame"] == [[f"closed_loop/{model}/body"]]
        assert "Boxes3D:half_sizes" in data[(f"{geometry}/body/visual_0", True)]
        assert "Cylinders3D:radii" in data[(f"{geometry}/left_wheel/visual_0", True)]
        world = f"/closed_loop/world/{model}"
        pose = data[(f"{world}/robot/base", False)]
        assert len(pose["t"]) == n
        assert pose["Transform3D:parent_frame"] == [["tf#/closed_loop/world"]] * n
        assert pose["Transform3D:child_frame"] == [[f"closed_loop/{model}/body"]] * n
        np.testing.assert_allclose(np.concatenate(pose["Transform3D:translation"]),
                                   np.column_stack([run.x[:, 0], run.x[:, 1], np.full(n, R)]), atol=1e-6)
        np.testing.assert_allclose(np.concatenate(pose["Transform3D:quaternion"]), quat_zyx(run.x[:, 2], run.x[:, 5]),
                                   atol=1e-6)
        wheel = data[(f"{world}/robot/joints/left_wheel_joint", False)]
        assert len(wheel["t"]) == n and wheel["Transform3D:child_frame"][0] == [f"closed_loop/{model}/left_wheel"]
        np.testing.assert_allclose(np.concatenate(wheel["Transform3D:translation"])[0], [0.0, L / 2, 0.0], atol=1e-6)
        assert (f"{world}/robot/joints/right_wheel_joint", False) in data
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
    # at the body's COM, where the plant pushes: (a₂, 0, c₂) in the body frame R_z(θ) R_y(ψ) at (X, Y, r)
    p = SEGWAY_SYSTEM["params"]
    theta, psi = run.x[10, 2], run.x[10, 5]
    com = np.array([run.x[10, 0], run.x[10, 1], R]) + np.array([
        np.cos(theta) * (p["a2"] * np.cos(psi) + p["c2"] * np.sin(psi)),
        np.sin(theta) * (p["a2"] * np.cos(psi) + p["c2"] * np.sin(psi)), -p["a2"] * np.sin(psi) + p["c2"] * np.cos(psi)])
    np.testing.assert_allclose(arrow["Arrows3D:origins"][0][0], com, atol=1e-6)
    # each model's robot carries its name, in the root link's frame, so identical URDFs can be told apart
    for model in runs:
        label = data[(f"/{urdf_entity('closed_loop', model)}/label", True)]
        assert label["Points3D:labels"] == [[model]] and label["CoordinateFrame:frame"] == [[f"closed_loop/{model}/body"]]


@pytest.mark.parametrize("yaw, pitch, roll", [(0.0, 0.3, 0.0), (1.2, 0.3, 0.0), (-2.0, -0.4, 0.0), (0.7, 0.0, 0.0),
                                              (0.7, -0.2, 0.5)])
def test_base_quaternion_is_yaw_then_pitch_then_roll(yaw, pitch, roll):
    """R = R_z(yaw) R_y(pitch) R_x(roll), against the product of the three rotation matrices."""
    qx, qy, qz, qw = quat_zyx(np.array([yaw]), np.array([pitch]), np.array([roll]))[0]
    rot = np.array([[1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
                    [2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)],
                    [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)]])
    c, s_ = np.cos, np.sin
    rz = np.array([[c(yaw), -s_(yaw), 0], [s_(yaw), c(yaw), 0], [0, 0, 1]])
    ry = np.array([[c(pitch), 0, s_(pitch)], [0, 1, 0], [-s_(pitch), 0, c(pitch)]])
    rx = np.array([[1, 0, 0], [0, c(roll), -s_(roll)], [0, s_(roll), c(roll)]])
    np.testing.assert_allclose(rot, rz @ ry @ rx, atol=1e-12)


def test_segway_wheels_roll_as_the_plants_wheels_turn():
    """The recording's wheel angles (integrated from v, θ̇ and ψ) against PyBullet's own wheel joint
    angles on a driven, turning run of the plant, sampled at the 20 Hz control rate."""
    from pipeline.plants.pybullet_segway import segway_pose

    with compose_config(["system=segway_sim"]) as cfg:
        plant = factories.make_plant(cfg)
        x0 = np.array(cfg.system.closed_loop.x0, dtype=np.float64)
    plant.reset(x0)
    cl = plant._client
    joint_angle = lambda j: cl.getJointState(plant._body, j)[0]  # noqa: E731
    q0 = np.array([joint_angle(j) for j in plant._wheels])
    xs, qs = [x0], [np.zeros(2)]
    for k in range(16):  # 0.8 s: forward, then turning, before the open-loop body tips far
        xs.append(plant.step(np.array([1.0, 1.0]) if k < 8 else np.array([2.0, -1.0]), 0.05))
        qs.append(np.array([joint_angle(j) for j in plant._wheels]) - q0)
    x, q = np.array(xs), np.array(qs)
    assert np.ptp(x[:, 4]) > 0.5 and np.ptp(q) > 1.0  # it did turn and roll
    pose = segway_pose(np.arange(len(x)) * 0.05, x, SEGWAY, SEGWAY_SYSTEM["params"])
    np.testing.assert_allclose(pose.joints["left_wheel_joint"], q[:, 0], atol=0.02)
    np.testing.assert_allclose(pose.joints["right_wheel_joint"], q[:, 1], atol=0.02)


def test_the_pushes_tab_draws_the_robustness_plants_payload(tmp_path):
    """segway_hw: the closed loops ran on the twin (a 2 kg weight fixed off centre), the pushes on the
    robustness plant (4 kg swinging): each group's URDF is the one its plant loaded."""
    from pipeline.plants.pybullet_segway import segway_urdf

    system = system_config("segway_hw")
    p, rb = system["params"], system["robustness"]
    closed = scene_for(system, SEGWAY)
    pushed = scene_for(system, SEGWAY, {**system["plant_args"], **rb["plant_args"]})
    keys = ("m_b", "m_w", "J_w", "a2", "c2", "A2", "B2", "C2", "r", "L")
    payload = {k: v for k, v in system["plant_args"].items() if k.startswith("payload")}
    assert closed.robot.urdf_text == segway_urdf(*(p[k] for k in keys), **payload)
    swing = {**payload, **{k: v for k, v in rb["plant_args"].items() if k.startswith("payload")}}
    assert pushed.robot.urdf_text == segway_urdf(*(p[k] for k in keys), **swing) != closed.robot.urdf_text
    assert 'type="continuous"' in pushed.robot.urdf_text.split('name="payload_joint"')[1][:40]
    data, _ = read_rrd(record_closed_loops(tmp_path / "r.rrd", "diffgp_test", {"gp": rollout(12, 7, 2)}, SEGWAY,
                                           SEGWAY_INPUTS, scene=closed, pushed={"gp": rollout(12, 7, 2, seed=3)},
                                           pushed_scene=pushed))
    for group in ("closed_loop", "pushes"):
        assert (f"/{urdf_entity(group, 'gp')}/segway/visual_geometries/payload/visual_0", True) in data
    assert not (tmp_path / "r.rrd.partial").exists()


def test_a_robot_the_config_cannot_build_is_refused_before_any_stage_runs(tmp_path):
    """config.check resolves system.robot: a URDF function short of parameters, a joint its URDF
    lacks, a file that is not URDF: one ConfigError naming it (nothing is recorded half-way)."""
    from pipeline.config import check

    cases = [(["system.robot.urdf=pipeline.plants.pybullet_segway.segway_urdf"],  # the pendulum has no r, L, …
              "cannot be called with system.params"),
             (["~system.robot.joints.hinge", "+system.robot.joints.pivot=theta"], "has no joint 'pivot'")]
    (tmp_path / "robot.xml").write_text("<mujoco/>")
    cases.append(([f"system.robot.urdf={tmp_path / 'robot.xml'}"], "is not URDF XML"))
    for overrides, message in cases:
        with compose_config(["system=pendulum", *overrides]) as cfg:
            with pytest.raises(ConfigError, match=message):
                check(cfg)


def test_the_pendulum_from_its_urdf(tmp_path):
    check_fixed_base_robot(tmp_path, "pendulum", {"hinge": "theta"})


def check_fixed_base_robot(tmp_path, system: str, joints: dict) -> None:
    """A system's URDF (the one its plant loads) posed by its joints (a revolute ``hinge`` turns by
    R_y(state), any other joint slides by the state along x), each model's robot 1 m further along
    y (no position states)."""
    sc = system_config(system)
    states = tuple(factories.system_coordinates(sc["model"], sc["params"], None, None, None)[0].state_names)
    inputs = ("u",)
    runs = {"gp": rollout(12, len(states), 1), "true": rollout(12, len(states), 1, seed=4)}
    path = record_closed_loops(tmp_path / "r.rrd", "diffgp_test", runs, states, inputs, scene=scene_for(sc, states))
    data, _ = read_rrd(path)
    for k, (model, run) in enumerate(runs.items()):
        world = f"/closed_loop/world/{model}/robot"
        base = np.concatenate(data[(f"{world}/base", False)]["Transform3D:translation"])
        np.testing.assert_allclose(base[:, 1], np.full(12, float(k)), atol=1e-6)
        for joint, state in joints.items():
            value = run.x[:, states.index(state)]
            transform = data[(f"{world}/joints/{joint}", False)]
            if joint == "hinge":
                np.testing.assert_allclose(np.concatenate(transform["Transform3D:quaternion"]),
                                           quat_zyx(np.zeros(12), value), atol=1e-6)
            else:
                np.testing.assert_allclose(np.concatenate(transform["Transform3D:translation"])[:, 0], value, atol=1e-6)
        assert any(e.startswith(f"/{urdf_entity('closed_loop', model)}/") for e, _ in data)
    assert not any(e.startswith("/closed_loop/world/goals") for e, _ in data)  # no goals in a hold task


def test_your_own_robot_from_a_urdf_file(tmp_path):
    """A user's robot: a URDF file and a map of states onto its base and joints (no code); a joint
    the URDF lacks, a base key or a state that does not exist, a missing file: errors naming them."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><cylinder radius="0.02" length="0.5"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
""")
    states = ("a", "b", "c")
    system = {"robot": {"urdf": str(urdf), "base": {"z": 0.3, "yaw": "c"}, "joints": {"shoulder": "a"}}}
    scene = scene_for(system, states)
    assert scene.robot.urdf_path == urdf
    run = rollout(12, 3, 1)
    data, reader = read_rrd(record_closed_loops(tmp_path / "r.rrd", "diffgp_test", {"gp": run}, states, ("u",),
                                                scene=scene))
    assert blueprint_views(reader)["3D"] == ["3D"]
    base = data[("/closed_loop/world/gp/robot/base", False)]
    np.testing.assert_allclose(np.concatenate(base["Transform3D:translation"])[:, 2], 0.3, atol=1e-6)
    np.testing.assert_allclose(np.concatenate(base["Transform3D:quaternion"]), quat_zyx(run.x[:, 2], 0.0), atol=1e-6)
    shoulder = np.concatenate(data[("/closed_loop/world/gp/robot/joints/shoulder", False)]["Transform3D:quaternion"])
    np.testing.assert_allclose(shoulder, quat_zyx(0.0, run.x[:, 0]), atol=1e-6)  # beyond its limits: not clamped
    assert (f"/{urdf_entity('closed_loop', 'gp')}/arm/visual_geometries/upper/visual_0", True) in data

    bad_joint = {"robot": {**system["robot"], "joints": {"elbow": "a"}}}
    with pytest.raises(ConfigError, match="no joint 'elbow'"):
        record_closed_loops(tmp_path / "bad.rrd", "diffgp_test", {"gp": run}, states, ("u",),
                            scene=scene_for(bad_joint, states))
    with pytest.raises(ConfigError, match=r"base: 'heading' is not one of"):
        scene_for({"robot": {**system["robot"], "base": {"heading": "c"}}}, states)
    with pytest.raises(ConfigError, match=r"joints.shoulder: 'q' is not a state"):
        scene_for({"robot": {**system["robot"], "joints": {"shoulder": "q"}}}, states)
    with pytest.raises(ConfigError, match=r"cannot read the URDF file .*missing.urdf"):
        scene_for({"robot": {"urdf": str(tmp_path / "missing.urdf")}}, states)


def test_a_robot_without_urdf_or_position_gets_no_3d_view(tmp_path):
    path = record_closed_loops(tmp_path / "r.rrd", "diffgp_test", {"gp": rollout(12, 3, 1)}, ("a", "b", "c"), ("u",))
    data, reader = read_rrd(path)
    assert blueprint_views(reader)["3D"] == [] and not any("/world/" in e for e, _ in data)
    assert len(data[("/closed_loop/gp/state/c/measured", False)]["t"]) == 12


def test_scene_from_each_system_config():
    """Every system under conf/system/ with a plant draws that plant's URDF, posed from its states."""
    scenes, states = {}, {}
    for system in sorted(p.stem for p in (CONF_DIR / "system").glob("*.yaml")):
        with compose_config([f"system={system}"]) as cfg:
            states[system] = factories.coordinates(cfg).state_names
            scenes[system] = scene_for(factories.plain(cfg.system), states[system])
    from pipeline.plants.pybullet_pendulum import pendulum_urdf
    from pipeline.plants.pybullet_segway import segway_urdf

    assert scenes["pendulum"].robot.urdf_text == pendulum_urdf(0.25, 0.5) and scenes["pendulum"].position is None
    sim = scenes["segway_sim"]
    p = SEGWAY_SYSTEM["params"]
    assert sim.robot.urdf_text == segway_urdf(*(p[k] for k in ("m_b", "m_w", "J_w", "a2", "c2", "A2", "B2", "C2",
                                                                 "r", "L")))
    assert sim.position == ("X", "Y") and sim.goals.shape == (5, 2) and sim.goal_radius == 1.0
    np.testing.assert_array_equal(scenes["segway_hw"].goals, [[3.0, 0.0]])
    assert all(scenes[s].robot is not None for s in scenes)
    assert scene_for({}, SEGWAY) == Scene(position=("X", "Y"))  # no robot configured: the path only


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
        assert ("/closed_loop/world/gp/robot/joints/hinge", False) in data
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
