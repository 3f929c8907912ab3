"""The pendulum in PyBullet: a point mass on a massless rod, torque-controlled, no damping."""

from __future__ import annotations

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
  </link>
  <link name="bob">
    <inertial>
      <origin xyz="0 0 {length}"/>
      <mass value="{mass}"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/>
    </inertial>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="pivot"/>
    <child link="bob"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
</robot>
"""


class PyBulletPendulum(Plant):
    """θ is the hinge angle about +y, θ = 0 with the mass straight above the pivot.

    Gravity −g ẑ gives a torque +m g l sin θ about +y, so the plant obeys
    θ̈ = (g/l) sin θ + u/(m l²), the model in :class:`pipeline.systems.Pendulum`.
    Physics steps of ``physics_dt`` (semi-implicit Euler); the torque is re-sent every step.
    """

    nx, nu = 2, 1

    def __init__(self, mass: float, length: float, gravity: float, physics_dt: float):
        self.physics_dt = physics_dt
        self._client = direct_client()
        self._client.setGravity(0, 0, -gravity)
        self._client.setTimeStep(physics_dt)
        with tempfile.TemporaryDirectory() as tmp:
            urdf = Path(tmp) / "pendulum.urdf"
            urdf.write_text(_URDF.format(mass=mass, length=length, inertia=_POINT_INERTIA))
            self._body = self._client.loadURDF(
                str(urdf), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
            )
        self._client.changeDynamics(self._body, 0, linearDamping=0.0, angularDamping=0.0,
                                    jointDamping=0.0, maxJointVelocity=1e4)
        self._client.setJointMotorControl2(self._body, 0, pybullet.VELOCITY_CONTROL, force=0.0)

    def reset(self, x: np.ndarray) -> None:
        self._client.resetJointState(self._body, 0, float(x[0]), float(x[1]))

    def state(self) -> np.ndarray:
        position, velocity, _, _ = self._client.getJointState(self._body, 0)
        return np.array([position, velocity], dtype=np.float64)

    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        torque = float(np.asarray(u).reshape(-1)[0])
        for _ in range(substeps_for(period, self.physics_dt)):
            self._client.setJointMotorControl2(self._body, 0, pybullet.TORQUE_CONTROL, force=torque)
            self._client.stepSimulation()
        return self.state()

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None
