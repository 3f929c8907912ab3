"""The pendulum in PyBullet: a point mass on a massless rod, torque-controlled, no damping."""

from __future__ import annotations

import platform
import tempfile
from pathlib import Path

import numpy as np
from pipeline.plants.base import Plant, substeps_for
from pipeline.plants.bullet import direct_client, pybullet

# Point mass: a tiny (but non-zero, for the solver) inertia about the mass centre.
_POINT_INERTIA = 1e-9

_URDF = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="pivot">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.08"/></geometry>
      <material name="pivot"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <link name="bob">
    <inertial>
      <origin xyz="0 0 {length}"/>
      <mass value="{mass}"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {half_length}"/>
      <geometry><cylinder radius="0.01" length="{length}"/></geometry>
      <material name="rod"><color rgba="0.6 0.6 0.6 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 {length}"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="bob"><color rgba="0.20 0.45 0.75 1"/></material>
    </visual>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="pivot"/>
    <child link="bob"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
</robot>
"""


def pendulum_urdf(mass: float, length: float) -> str:
    """The URDF text of the pendulum: the fixed link ``pivot`` and the continuous joint ``hinge``
    about +y carrying the link ``bob``, a point mass ``mass`` [kg] at ``length`` [m] along its +z
    (hinge angle θ = 0: straight above the pivot); visuals (a rod and a ball) for the recordings."""
    return _URDF.format(mass=mass, length=length, half_length=0.5 * float(length), inertia=_POINT_INERTIA)


class PyBulletPendulum(Plant):
    """θ is the hinge angle about +y, θ = 0 with the mass straight above the pivot.

    Gravity −g ẑ gives a torque +m g l sin θ about +y, so the plant obeys
    θ̈ = (g/l) sin θ + u/(m l²), the model in :class:`pipeline.systems.Pendulum`.
    Physics steps of ``physics_dt`` (semi-implicit Euler) under the held torque. A hold of n steps
    is one ``stepSimulation`` call of n internal substeps (Bullet's fixed-step mode, substep
    fixedTimeStep / numSubSteps, the torque applied at each), where that division and Bullet's
    step count are exact in floating point (:func:`one_call_holds`; the trajectory is the
    per-step loop's bit for bit, tests/test_plant.py); otherwise n calls of one step, the torque
    re-sent at each. (500 Python-level calls per 0.05 s hold were two thirds of the plant's time.)
    """

    nx, nu = 2, 1

    def __init__(self, mass: float, length: float, gravity: float, physics_dt: float):
        self.physics_dt = physics_dt
        self._client = direct_client()
        self._client.setGravity(0, 0, -gravity)
        self._client.setTimeStep(physics_dt)
        with tempfile.TemporaryDirectory() as tmp:
            urdf = Path(tmp) / "pendulum.urdf"
            urdf.write_text(pendulum_urdf(mass, length))
            self._body = self._client.loadURDF(
                str(urdf), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
            )
        self._client.changeDynamics(self._body, 0, linearDamping=0.0, angularDamping=0.0,
                                    jointDamping=0.0, maxJointVelocity=1e4)
        self._client.setJointMotorControl2(self._body, 0, pybullet.VELOCITY_CONTROL, force=0.0)
        self._substeps_per_call = None  # the numSubSteps the engine is set to (None: not set yet)

    def reset(self, x: np.ndarray) -> None:
        self._client.resetJointState(self._body, 0, float(x[0]), float(x[1]))
        self._substeps_per_call = None  # the engine's step settings are set again at the next hold

    def state(self) -> np.ndarray:
        position, velocity, _, _ = self._client.getJointState(self._body, 0)
        return np.array([position, velocity], dtype=np.float64)

    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        torque = float(np.asarray(u).reshape(-1)[0])
        n = substeps_for(period, self.physics_dt)
        per_call = n if one_call_holds(n, self.physics_dt) else 1
        if per_call != self._substeps_per_call:
            self._client.setPhysicsEngineParameter(fixedTimeStep=per_call * self.physics_dt, numSubSteps=per_call)
            self._substeps_per_call = per_call
        for _ in range(n // per_call):
            self._client.setJointMotorControl2(self._body, 0, pybullet.TORQUE_CONTROL, force=torque)
            self._client.stepSimulation()
        return self.state()

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None


def one_call_holds(n: int, physics_dt: float) -> bool:
    """Whether one ``stepSimulation`` of n substeps integrates exactly n steps of ``physics_dt``:
    Bullet's fixed-step mode takes the substep h = (n·dt)/n, adds n·dt to its clock t, runs
    int(t / h) substeps and keeps t − int(t / h)·h for the next call. That is n steps of dt with the
    clock back at exactly 0 when h == dt and t / h == n in double precision (true for this
    project's holds) and Bullet computes t − n·h as a rounded product and a subtraction: then n·h is
    the very product n·dt that made t. A build that fuses it into one multiply-add (FMA is
    baseline on arm64, where compilers contract by default) keeps the product's rounding residual,
    and a negative one makes a later hold run n − 1 substeps. PyBullet's x86-64 wheels target the
    baseline instruction set, without FMA, so only there is a hold one call; elsewhere, and for a
    hold failing the check, one substep per call (exact anywhere: t = dt, int(t / dt) = 1, t − dt = 0)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    held = n * physics_dt
    h = held / n
    return h == physics_dt and held / h == n
