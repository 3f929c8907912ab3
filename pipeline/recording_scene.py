"""The 3D scene of a rerun recording: the robot's body posed from the state each step, the XY path,
the planned XY path, the goals and the pushes.

The body is chosen by the system's states and parameters, not by its name (a new robot with the
same coordinates gets the same drawing, and this file names no system), and is drawn from rerun
primitives with the dimensions of the PyBullet plants (not from a URDF: the plants' URDFs carry
collision geometry only, some none at all):

- ``wheeled`` (states X, Y, θ, ψ; params r, L; the segway): a body box 0.25 × 0.8L × 0.7 m
  centred 0.45 m above the axle and two wheels of radius r, L apart; pose
  ``T = (X, Y, r) · R_z(θ) · R_y(ψ)`` (ψ > 0 leans the body forward along the heading);
- ``cart_rod`` (states p, θ; a ``*length`` param l; the cart-pole): a cart box at (p, 0, 0) on a
  ±2 m rail carrying a rod of length l turned by ``R_y(θ)`` (θ = 0 upright, top toward +p for θ > 0);
- ``pivot_rod`` (state θ; a ``*length`` param l; the pendulum): a rod of length l from a fixed
  pivot to the bob, ``R_y(θ)``.

Each model's robot sits in one world under ``<group>/world/<model>/``; wheeled robots share the
plane (their paths overlay), rods stand side by side, 1 m apart along y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

BODIES = ("wheeled", "cart_rod", "pivot_rod")
_POSE_STATES = {"wheeled": ("X", "Y", "theta", "psi"), "cart_rod": ("p", "theta"), "pivot_rod": ("theta",)}
SPACING = 1.0  # m between side-by-side rods


@dataclass(frozen=True)
class Scene:
    """What the 3D view shows besides the time series.

    ``body``: one of :data:`BODIES` or None (no robot drawn); ``size``: its lengths [m] (wheeled:
    wheel radius r and track L; rods: length l); ``position``: the two planar position states
    (the XY path) or None; ``goals``: (k, 2) goal positions [m] with ``goal_radius`` [m]. The
    default scene draws nothing in 3D (a robot known only by its logs).
    """

    body: str | None = None
    size: dict | None = None
    position: tuple[str, str] | None = None
    goals: np.ndarray | None = None
    goal_radius: float | None = None

    def __post_init__(self):
        if self.body is not None and self.body not in BODIES:
            raise ValueError(f"recording scene: body '{self.body}' is not one of {BODIES}")


def scene_for(system: dict, state_names) -> Scene:
    """The scene of a system config (``cfg.system`` as a plain dict): the body its states and
    params allow (see the module), the XY path from ``closed_loop.position`` where both are
    states, the goals of ``closed_loop``."""
    params, names = system.get("params") or {}, set(state_names)
    lengths = [float(v) for k, v in params.items() if k == "length" or str(k).endswith("_length")]
    body, size = None, None
    if set(_POSE_STATES["wheeled"]) <= names and {"r", "L"} <= set(params):
        body, size = "wheeled", {"r": float(params["r"]), "L": float(params["L"])}
    elif lengths and set(_POSE_STATES["cart_rod"]) <= names:
        body, size = "cart_rod", {"l": lengths[0]}
    elif lengths and set(_POSE_STATES["pivot_rod"]) <= names:
        body, size = "pivot_rod", {"l": lengths[0]}
    task = system.get("closed_loop") or {}
    pos = tuple(task.get("position") or ("X", "Y"))
    position = pos if len(pos) == 2 and set(pos) <= names else None
    goals = task.get("goals") if position else None
    return Scene(body=body, size=size, position=position,
                 goals=np.asarray(goals, dtype=np.float64).reshape(-1, 2) if goals else None,
                 goal_radius=float(task.get("goal_radius", 1.0)) if goals else None)


def quat_zy(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w), shape (n, 4), of R_z(yaw) · R_y(pitch)."""
    cz, sz, cy, sy = np.cos(yaw / 2), np.sin(yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    return np.column_stack([-sz * sy, cz * sy, sz * cy, cz * cy])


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


def log_robot(rec, world: str, model: str, k: int, run, state_names, scene: Scene, color, t) -> None:
    """Model ``model``'s robot (static parts, per-step pose), path, planned path and pushes."""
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
    if scene.body == "wheeled":
        r, L = scene.size["r"], scene.size["L"]
        trans = np.column_stack([x[:, idx["X"]], x[:, idx["Y"]], np.full(n, r)])
        quat = quat_zy(x[:, idx["theta"]], x[:, idx["psi"]])
        rec.send_columns(f"{base}/robot", indexes=[t], strict=True,
                         columns=rr.Transform3D.columns(translation=trans, quaternion=quat))
        rec.log(f"{base}/robot/body", rr.Boxes3D(half_sizes=[[0.125, 0.4 * L, 0.35]], centers=[[0.0, 0.0, 0.45]],
                                                 colors=[color], fill_mode="solid", labels=[model]), static=True)
        rec.log(f"{base}/robot/wheels", rr.Cylinders3D(lengths=[0.06, 0.06], radii=[r, r],
                                                       centers=[[0.0, L / 2, 0.0], [0.0, -L / 2, 0.0]],
                                                       rotation_axis_angles=[rr.RotationAxisAngle([1, 0, 0],
                                                                                                  np.pi / 2)] * 2,
                                                       colors=[60, 60, 60], fill_mode="solid"), static=True)
        heading = np.column_stack([np.cos(x[:, idx["theta"]]), np.sin(x[:, idx["theta"]]), np.zeros(n)])
        _log_pushes(rec, f"{base}/push", run, trans + [0.0, 0.0, 0.45], heading)
    elif scene.body in ("pivot_rod", "cart_rod"):
        l, y, arm = scene.size["l"], k * SPACING, f"{base}/robot/rod"
        if scene.body == "pivot_rod":  # the pivot 1.2 l above the ground, so the hanging rod clears it
            rec.log(f"{base}/robot", rr.Transform3D(translation=[0.0, y, 1.2 * l]), static=True)
            rec.log(f"{base}/robot/pivot", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.03, colors=[60, 60, 60]), static=True)
            rec.log(f"{arm}/bob", rr.Points3D([[0.0, 0.0, l]], radii=0.05, colors=[color]), static=True)
        else:
            rec.log(f"{world}/rail_{model}", rr.LineStrips3D([[[-2.0, y, 0.0], [2.0, y, 0.0]]], radii=0.01,
                                                            colors=[120, 120, 120]), static=True)
            rec.send_columns(f"{base}/robot", indexes=[t], strict=True, columns=rr.Transform3D.columns(
                translation=np.column_stack([x[:, idx["p"]], np.full(n, y), np.zeros(n)])))
            rec.log(f"{base}/robot/cart", rr.Boxes3D(half_sizes=[[0.15, 0.1, 0.05]], colors=[60, 60, 60],
                                                     fill_mode="solid"), static=True)
        rec.send_columns(arm, indexes=[t], strict=True,
                         columns=rr.Transform3D.columns(quaternion=quat_zy(np.zeros(n), x[:, idx["theta"]])))
        rec.log(f"{arm}/line", rr.LineStrips3D([[[0.0, 0.0, 0.0], [0.0, 0.0, l]]], radii=0.015, colors=[color],
                                               labels=[model]), static=True)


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
