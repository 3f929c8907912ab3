"""The cart-pole in PyBullet, built from the reference parameters (shared/reference/cartpole.md).

A fixed, massless rail; a prismatic joint along +x carries the cart (mass M); a revolute hinge
about +y on the cart carries a uniform rod (mass m, length l, centre l/2 above the hinge,
inertia m l²/12 about its centre for rotation about y). A right-handed rotation θ about +y
takes the rod's axis +ẑ to (sin θ, 0, cos θ), so the hinge angle is the model's θ: zero
upright, positive with the rod's top toward +p. The URDF is written from the parameters at
construction (pybullet_data's ``cartpole.urdf`` carries placeholder inertias).

Each physics step of ``physics_dt`` the rail joint receives the force F − b ṗ, with ṗ read at
the start of the step (viscous cart friction as an explicit force; PyBullet's joint damping is
left at 0), the hinge none. Link damping is 0 and the default velocity motors are off, so the
plant obeys the equations of :class:`pipeline.systems.cartpole.CartPole` up to the first-order
error of PyBullet's semi-implicit Euler step.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from pipeline.plants.base import Plant, substeps_for
from pipeline.plants.bullet import direct_client, pybullet

# Rotational inertias that play no part in the planar motion (the cart only translates; the
# rod turns about y only): tiny but non-zero, for the solver.
_UNUSED_INERTIA = 1e-9

_URDF = """<?xml version="1.0"?>
<robot name="cartpole">
  <link name="rail">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual>
      <geometry><box size="4 0.02 0.02"/></geometry>
      <material name="rail"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <link name="cart">
    <inertial>
      <mass value="{cart_mass!r}"/>
      <inertia ixx="{unused!r}" ixy="0" ixz="0" iyy="{unused!r}" iyz="0" izz="{unused!r}"/>
    </inertial>
    <visual>
      <geometry><box size="0.3 0.2 0.1"/></geometry>
      <material name="cart"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 {half_length!r}"/>
      <mass value="{pole_mass!r}"/>
      <inertia ixx="{rod_inertia!r}" ixy="0" ixz="0" iyy="{rod_inertia!r}" iyz="0" izz="{unused!r}"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {half_length!r}"/>
      <geometry><cylinder radius="0.015" length="{length!r}"/></geometry>
      <material name="pole"><color rgba="0.20 0.45 0.75 1"/></material>
    </visual>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1e6" upper="1e6" effort="1e9" velocity="1e6"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="hinge" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
</robot>
"""


def cartpole_urdf(cart_mass: float, pole_mass: float, pole_length: float) -> str:
    """The URDF text of the cart-pole with these masses [kg] and rod length [m]: the fixed link
    ``rail``, the prismatic joint ``slider`` (along +x: p) carrying ``cart``, the continuous joint
    ``hinge`` (about +y: θ) carrying ``pole``; visuals (a rail, a box cart, a rod) for the recordings."""
    return _URDF.format(cart_mass=float(cart_mass), pole_mass=float(pole_mass),
                        half_length=0.5 * float(pole_length), length=float(pole_length),
                        rod_inertia=float(pole_mass) * float(pole_length) ** 2 / 12.0, unused=_UNUSED_INERTIA)


class PyBulletCartPole(Plant):
    """x = [p, ṗ, θ, θ̇] read from the slider and hinge joints; u = [F] in N along +p."""

    nx, nu = 4, 1

    def __init__(self, physics_dt: float, cart_mass: float, pole_mass: float, pole_length: float,
                 friction: float, gravity: float):
        self.physics_dt, self.friction = physics_dt, float(friction)
        self._tmp = tempfile.TemporaryDirectory(prefix="cartpole-urdf-")
        self.urdf_path = Path(self._tmp.name) / "cartpole.urdf"
        self.urdf_path.write_text(cartpole_urdf(cart_mass, pole_mass, pole_length))
        self._client = direct_client()
        cl = self._client
        cl.setGravity(0, 0, -gravity)
        cl.setTimeStep(physics_dt)
        self._body = cl.loadURDF(str(self.urdf_path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        joints = {cl.getJointInfo(self._body, j)[1].decode(): j for j in range(cl.getNumJoints(self._body))}
        self._slider, self._hinge = joints["slider"], joints["hinge"]
        for j in (self._slider, self._hinge):
            cl.changeDynamics(self._body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              maxJointVelocity=1e4)
            cl.setJointMotorControl2(self._body, j, pybullet.VELOCITY_CONTROL, force=0.0)

    def reset(self, x: np.ndarray) -> None:
        p, p_dot, theta, theta_dot = (float(a) for a in np.asarray(x).reshape(4))
        self._client.resetJointState(self._body, self._slider, p, p_dot)
        self._client.resetJointState(self._body, self._hinge, theta, theta_dot)

    def state(self) -> np.ndarray:
        (p, p_dot, _, _), (theta, theta_dot, _, _) = self._client.getJointStates(self._body,
                                                                                 [self._slider, self._hinge])
        return np.array([p, p_dot, theta, theta_dot], dtype=np.float64)

    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        force = float(np.asarray(u).reshape(-1)[0])
        cl = self._client
        for _ in range(substeps_for(period, self.physics_dt)):
            p_dot = cl.getJointState(self._body, self._slider)[1]
            cl.setJointMotorControl2(self._body, self._slider, pybullet.TORQUE_CONTROL,
                                     force=force - self.friction * p_dot)
            cl.stepSimulation()
        return self.state()

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
