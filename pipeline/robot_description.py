"""The robot drawn in the rerun recordings: its URDF, and the pose each state gives it.

``system.robot`` (:class:`pipeline.config.RobotConfig`) names

- ``urdf``: a URDF file (a path: it ends in ``.urdf`` or ``.xml`` or holds a ``/``; relative to
  the working directory; a user's own robot, its meshes resolved beside it) or the import path of
  a function that writes the URDF text from the system's parameters (it is called with the
  ``system.params`` and plant arguments its signature names: the built-in plants load that same
  text into PyBullet, payload included);
- how a state trajectory poses it, either ``pose``: the import path of a function
  ``(t, x, state_names, params) -> RobotPose`` (e.g. wheels whose angle integrates the speed), or
  ``base`` and ``joints``: the root link's pose, each of ``x, y, z`` [m] and ``roll, pitch, yaw``
  [rad] a state name or a constant (0 where absent), R = R_z(yaw) R_y(pitch) R_x(roll); each
  joint's value (rad, or m for a prismatic joint) a state name.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Callable
from xml.etree import ElementTree

import numpy as np

from pipeline.errors import ConfigError
from pipeline.plugins import locate

BASE_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class RobotPose:
    """The URDF's pose over n steps: ``translation`` (n, 3) [m] and ``quaternion`` (n, 4) (x, y, z, w)
    of the root link in the world, ``joints`` {joint name: (n,) value}; ``push_point`` (n, 3) [m]:
    where a push acts (e.g. the body's centre of mass), None: the root link's origin."""

    translation: np.ndarray
    quaternion: np.ndarray
    joints: dict[str, np.ndarray]
    push_point: np.ndarray | None = None


@dataclass(frozen=True)
class Robot:
    """A URDF (``urdf_text``; ``urdf_path`` where it is a file, so its meshes resolve) and the map
    ``pose(t, x) -> RobotPose`` from a run's times (n,) and states (n, nx)."""

    urdf_text: str
    pose: Callable[[np.ndarray, np.ndarray], RobotPose]
    urdf_path: Path | None = None


def quat_zyx(yaw, pitch, roll=0.0) -> np.ndarray:
    """Quaternions (x, y, z, w), shape (n, 4), of R_z(yaw) · R_y(pitch) · R_x(roll)."""
    yaw, pitch, roll = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (yaw, pitch, roll)))
    cz, sz = np.cos(yaw / 2), np.sin(yaw / 2)
    cy, sy = np.cos(pitch / 2), np.sin(pitch / 2)
    cx, sx = np.cos(roll / 2), np.sin(roll / 2)
    return np.column_stack([sx * cy * cz - cx * sy * sz, cx * sy * cz + sx * cy * sz,
                            cx * cy * sz - sx * sy * cz, cx * cy * cz + sx * sy * sz])


def mapped_pose(base: dict, joints: dict, state_names) -> Callable[[np.ndarray, np.ndarray], RobotPose]:
    """The ``base`` / ``joints`` map of the module docstring as a function of (t, x)."""
    index = {s: i for i, s in enumerate(state_names)}

    def value(x: np.ndarray, spec) -> np.ndarray:
        return x[:, index[spec]] if isinstance(spec, str) else np.full(len(x), float(spec))

    def pose(t: np.ndarray, x: np.ndarray) -> RobotPose:
        v = {k: value(x, base.get(k, 0.0)) for k in BASE_KEYS}
        return RobotPose(translation=np.column_stack([v["x"], v["y"], v["z"]]),
                         quaternion=quat_zyx(v["yaw"], v["pitch"], v["roll"]),
                         joints={name: x[:, index[s]].astype(np.float64) for name, s in joints.items()})

    return pose


def check_mapping(base: dict, joints: dict, state_names, key: str = "system.robot") -> None:
    """A ConfigError naming the entry of ``base`` / ``joints`` that is not a known key, a state or
    (for ``base``) a number."""
    states = set(state_names)
    for k, spec in base.items():
        if k not in BASE_KEYS:
            raise ConfigError(f"{key}.base: '{k}' is not one of {list(BASE_KEYS)}")
        if isinstance(spec, str) and spec not in states:
            raise ConfigError(f"{key}.base.{k}: '{spec}' is not a state ({sorted(states)}) or a number")
        if not isinstance(spec, (str, int, float)) or isinstance(spec, bool):
            raise ConfigError(f"{key}.base.{k}: {spec!r} is not a state name or a number")
    for name, s in joints.items():
        if s not in states:
            raise ConfigError(f"{key}.joints.{name}: '{s}' is not a state ({sorted(states)})")


def urdf_joints(text: str, source: str) -> list[str]:
    """The joint names of a URDF text; a ConfigError naming ``source`` where it is not URDF XML."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise ConfigError(f"system.robot.urdf: {source} is not URDF XML ({exc})") from None
    if root.tag != "robot":
        raise ConfigError(f"system.robot.urdf: {source} is not URDF XML (its root element is <{root.tag}>, not <robot>)")
    return [j.get("name") for j in root.iter("joint")]


def _urdf_text(source: str, params: dict) -> tuple[str, Path | None]:
    """The URDF text of ``system.robot.urdf`` (a file, or a function of ``params``) and its file."""
    if "/" in source or source.lower().endswith((".urdf", ".xml")):
        path = Path(source)
        try:
            return path.read_text(), path
        except OSError as exc:
            raise ConfigError(f"system.robot.urdf: cannot read the URDF file {path} ({exc.strerror})") from None
    write = locate(source, "system.robot.urdf")
    names = inspect.signature(write).parameters
    kwargs = {k: v for k, v in params.items() if k in names}
    try:
        inspect.signature(write).bind(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"system.robot.urdf: {source} cannot be called with system.params and plant_args "
                          f"{sorted(kwargs)} ({exc})") from None
    return write(**kwargs), None


def robot_for(system: dict, state_names, plant_args: dict | None = None) -> Robot | None:
    """The robot of a system config (``cfg.system`` as a plain dict), None without ``robot``; a
    URDF function gets ``system.params`` updated by ``plant_args`` (default ``system.plant_args``:
    the plant the closed loops ran on). A ConfigError names an unreadable or non-URDF file, a
    function it cannot call, a joint the URDF lacks, a state or base key that does not exist."""
    spec = system.get("robot")
    if not spec:
        return None
    args = plant_args if plant_args is not None else (system.get("plant_args") or {})
    text, path = _urdf_text(str(spec["urdf"]), {**(system.get("params") or {}), **args})
    joints = urdf_joints(text, str(spec["urdf"]))
    params = system.get("params") or {}
    if spec.get("pose"):
        fn = locate(str(spec["pose"]), "system.robot.pose")
        names_ = tuple(state_names)
        return Robot(text, lambda t, x: fn(t, x, names_, params), path)
    base, mapped = dict(spec.get("base") or {}), dict(spec.get("joints") or {})
    check_mapping(base, mapped, state_names)
    missing = [j for j in mapped if j not in joints]
    if missing:
        raise ConfigError(f"system.robot.joints: the URDF {spec['urdf']} has no joint {missing[0]!r} (it has {joints})")
    return Robot(text, mapped_pose(base, mapped, state_names), path)
