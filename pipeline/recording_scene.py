"""The 3D scene of a rerun recording: the robot from its URDF, posed from the state each step,
the XY path, the planned XY path, the goals and the pushes.

The robot is the system's ``system.robot`` (:mod:`pipeline.robot_description`): its URDF is
loaded with rerun's URDF support (``rerun.urdf.UrdfTree``: the links' geometry and the fixed
joints' transforms, its frames prefixed ``<group>/<model>/`` so that each model's robot is its
own), then per step the root link's pose in the world (``<world>/<model>/robot/base``) and each
moved joint's transform (``<world>/<model>/robot/joints/<joint>``) are sent as columns. rerun
0.41 files a URDF's geometry under a single-segment entity prefix (``robot_<group>_<model>``); the
3D view names those entities, and their explicit frames place them in the world.

A robot with planar position states (``closed_loop.position``, default X, Y) is drawn where the
state puts it, every model's robot on the same plane (their paths overlay); one without stands
beside the others, 1 m apart along y.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
from rerun.urdf import UrdfTree

from pipeline.errors import ConfigError
from pipeline.robot_description import Robot, robot_for

SPACING = 1.0  # m between side-by-side robots that have no position states


@dataclass(frozen=True)
class Scene:
    """What the 3D view shows besides the time series.

    ``robot``: the URDF and its pose map, or None (no robot drawn); ``position``: the two planar
    position states (the XY path) or None; ``goals``: (k, 2) goal positions [m] with
    ``goal_radius`` [m]. The default scene draws nothing in 3D (a robot known only by its logs).
    """

    robot: Robot | None = None
    position: tuple[str, str] | None = None
    goals: np.ndarray | None = None
    goal_radius: float | None = None

    @property
    def has_3d(self) -> bool:
        return self.robot is not None or self.position is not None


def scene_for(system: dict, state_names, plant_args: dict | None = None) -> Scene:
    """The scene of a system config (``cfg.system`` as a plain dict): its ``robot`` (its URDF as the
    plant with ``plant_args`` builds it, default ``system.plant_args``), the XY path from
    ``closed_loop.position`` where both are states, the goals of ``closed_loop``."""
    names = set(state_names)
    task = system.get("closed_loop") or {}
    pos = tuple(task.get("position") or ("X", "Y"))
    position = pos if len(pos) == 2 and set(pos) <= names else None
    goals = task.get("goals") if position else None
    return Scene(robot=robot_for(system, state_names, plant_args), position=position,
                 goals=np.asarray(goals, dtype=np.float64).reshape(-1, 2) if goals else None,
                 goal_radius=float(task.get("goal_radius", 1.0)) if goals else None)


def urdf_entity(group: str, model: str) -> str:
    """The entity prefix under which model ``model``'s URDF geometry of group ``group`` is filed."""
    return f"robot_{group}_{model}"


def circle(center, radius: float, n: int = 48) -> np.ndarray:
    """(n+1, 3) points of a closed circle in the ground plane."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a), np.zeros(n + 1)])


def log_goals(rec, world: str, scene: Scene) -> None:
    """The goals (static): points labelled in order and their ``goal_radius`` circles."""
    if scene.goals is None:
        return
    g = scene.goals
    rec.log(f"{world}/goals", rr.Points3D(np.column_stack([g, np.zeros(len(g))]), radii=0.08, colors=[230, 160, 0],
                                          labels=[f"goal {k + 1}" for k in range(len(g))]), static=True)
    rec.log(f"{world}/goals/radius", rr.LineStrips3D([circle(c, scene.goal_radius) for c in g], radii=0.01,
                                                     colors=[230, 160, 0]), static=True)


def log_robot(rec, group: str, model: str, k: int, run, state_names, scene: Scene, color, t) -> None:
    """Model ``model``'s robot (the URDF, its per-step pose), path, planned path and pushes."""
    world = f"{group}/world"
    idx = {n: i for i, n in enumerate(state_names)}
    base = f"{world}/{model}"
    x = run.x
    n = len(run.t)
    if scene.position is not None:
        ix, iy = idx[scene.position[0]], idx[scene.position[1]]
        rec.log(f"{base}/path", rr.LineStrips3D([np.column_stack([x[:, ix], x[:, iy], np.zeros(n)])], radii=0.015,
                                                colors=[color]), static=True)
        if run.plan_x is not None and run.plan_x.size:
            m = run.plan_x.shape[1]
            strips = np.concatenate([run.plan_x[:, :, [ix, iy]], np.full((n, m, 1), 0.01)], axis=2)
            rec.send_columns(f"{base}/plan", indexes=[t], strict=True,
                             columns=rr.LineStrips3D.columns(strips=list(strips)).partition(np.ones(n, dtype=int)))
            rec.log(f"{base}/plan", rr.LineStrips3D.from_fields(radii=0.01, colors=[_lighter(color)]), static=True)
    if scene.robot is None or n == 0:
        return
    pose = scene.robot.pose(np.asarray(run.t, dtype=np.float64), x)
    shift = np.array([0.0, k * SPACING, 0.0]) if scene.position is None else np.zeros(3)
    tree = _log_urdf(rec, scene.robot, group, model)
    root = f"{group}/{model}/{tree.root_link().name}"
    rec.send_columns(f"{base}/robot/base", indexes=[t], strict=True, columns=rr.Transform3D.columns(
        translation=pose.translation + shift, quaternion=pose.quaternion, parent_frame=[f"tf#/{world}"] * n,
        child_frame=[root] * n))
    # the model's name, in its colour, on the robot (every model draws the same URDF)
    rec.log(f"{urdf_entity(group, model)}/label", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.05, colors=[color],
                                                             labels=[model], show_labels=True),
            rr.CoordinateFrame(root), static=True)
    for name, values in pose.joints.items():
        joint = tree.get_joint_by_name(name)
        if joint is None:
            raise ConfigError(f"system.robot.joints: the URDF of {model}'s robot has no joint '{name}' "
                              f"(it has {[j.name for j in tree.joints()]})")
        rec.send_columns(f"{base}/robot/joints/{name}", indexes=[t], strict=True,
                         columns=joint.compute_transform_columns(np.asarray(values, dtype=np.float64), clamp=False))
    at = pose.push_point if pose.push_point is not None else pose.translation
    _log_pushes(rec, f"{base}/push", run, at + shift, _heading(pose.quaternion))


def _log_urdf(rec, robot: Robot, group: str, model: str) -> UrdfTree:
    """The URDF's geometry and fixed transforms, its frames prefixed ``<group>/<model>/``."""
    kwargs = dict(entity_path_prefix=urdf_entity(group, model), frame_prefix=f"{group}/{model}/",
                  static_transform_entity_path=f"{group}/world/{model}/robot/tf_static")
    if robot.urdf_path is not None:
        tree = UrdfTree.from_file_path(robot.urdf_path, **kwargs)
        tree.log_urdf_to_recording(rec)
        return tree
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "robot.urdf"
        path.write_text(robot.urdf_text)
        tree = UrdfTree.from_file_path(path, **kwargs)
        tree.log_urdf_to_recording(rec)
    return tree


def _heading(quaternion: np.ndarray) -> np.ndarray:
    """(n, 3) unit vectors along the root link's x axis projected on the ground (the push direction)."""
    qx, qy, qz, qw = quaternion.T
    forward = np.column_stack([1 - 2 * (qy**2 + qz**2), 2 * (qx * qy + qw * qz), np.zeros(len(qw))])
    norm = np.linalg.norm(forward, axis=1, keepdims=True)
    return np.where(norm > 1e-9, forward / np.maximum(norm, 1e-9), [1.0, 0.0, 0.0])


def push_times(run) -> list[float]:
    """Times [s] at which pushes were applied (``meta['push_times']``), [] for an unpushed run."""
    return [float(p) for p in (run.meta or {}).get("push_times", []) or []]


def _log_pushes(rec, entity: str, run, origins: np.ndarray, heading: np.ndarray) -> None:
    """An arrow along the push (forward, its length 0.02 m per N·s) at each push, cleared 0.5 s later."""
    times = push_times(run)
    if not times:
        return
    impulse = float(run.meta.get("impulse", 1.0))
    for tp in times:
        k = min(int(np.searchsorted(run.t, tp - 1e-9)), len(run.t) - 1)
        rec.set_time("t", duration=tp)
        rec.log(entity, rr.Arrows3D(origins=[origins[k]], vectors=[0.02 * impulse * heading[k]], radii=0.02,
                                    colors=[220, 30, 30], labels=[f"push {impulse:g} N·s"]))
        rec.set_time("t", duration=tp + 0.5)
        rec.log(entity, rr.Clear(recursive=False))
    rec.reset_time()


def _lighter(color) -> list[int]:
    return [int(c + (255 - c) * 0.5) for c in color]
