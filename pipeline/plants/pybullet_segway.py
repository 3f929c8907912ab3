"""The Ninebot segway as a PyBullet rigid-body build: a body on two wheels, on a plane.

Built from the reference parameters (shared/reference/segway.md): the body (mass m_b, inertia
diag(A₂, B₂, C₂) about its COM, COM at (a₂, 0, c₂) from the axle centre), two wheels (mass m_w,
spin inertia J_w, radius r, L apart). Each wheel joint gets the torque K·u − b·r·q̇ (motor plus
the model's viscous friction b on v − rψ̇ = r·q̇), re-sent every physics step; PyBullet's own
joint motors and damping are off. Wheels collide as spheres of radius r (point contact).

State read back, x = [X, Y, θ, v, θ̇, ψ, ψ̇]:
- (X, Y): midpoint of the two wheel centres in the world plane;
- f = ŷ_body × ẑ, the horizontal forward direction; θ = atan2(f_y, f_x), unwrapped over time;
- v = (ṗ_left + ṗ_right)/2 · f;  θ̇ = ω · ẑ;  ψ = atan2(ẑ_body · f, ẑ_body · ẑ);  ψ̇ = ω · ŷ_body.

Optional disturbances for robustness tests (keyword-only, all off by default; off, the build and
its trajectories are exactly those without them):
- payload: a point-like mass m_p (a sphere of radius 0.05 m: inertia ⅖·m_p·0.05² per axis, same
  collision sphere) at ``payload_offset`` (body frame, from the axle centre) on a fixed joint; or,
  with ``payload_swing``, hanging ``payload_arm`` below that pivot on a massless arm, a passive,
  undamped revolute joint about ŷ_body (joint angle q = 0: arm along −ẑ_body).
- actuation delay: each wheel command takes effect ``actuation_delay`` seconds (whole physics
  steps) after it is given; before that the previous one is applied (a FIFO of substeps).
- pushes: ``push(J, Δt)`` applies a force J/Δt [N] at the body COM along f for the next Δt
  seconds of physics steps.
"""

from __future__ import annotations

import math
import tempfile
from collections import deque
from pathlib import Path

import numpy as np
from pipeline.plants.base import Plant, substeps_for
from pipeline.plants.bullet import direct_client, pybullet
from pipeline.robot_description import RobotPose, quat_zyx


_URDF = """<?xml version="1.0"?>
<robot name="segway">
  <link name="body">
    <inertial>
      <origin xyz="{a2} 0 {c2}"/>
      <mass value="{m_b}"/>
      <inertia ixx="{A2}" ixy="0" ixz="0" iyy="{B2}" iyz="0" izz="{C2}"/>
    </inertial>
    <collision>
      <origin xyz="0 0 {body_z}"/>
      <geometry><box size="{body_depth} {body_width} {body_height}"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 {body_z}"/>
      <geometry><box size="{body_depth} {body_width} {body_height}"/></geometry>
      <material name="body"><color rgba="0.20 0.45 0.75 1"/></material>
    </visual>
  </link>
  {wheels}
</robot>
"""

_WHEEL = """
  <link name="{name}">
    <inertial>
      <mass value="{m_w}"/>
      <inertia ixx="{it}" ixy="0" ixz="0" iyy="{J_w}" iyz="0" izz="{it}"/>
    </inertial>
    <collision><geometry><sphere radius="{r}"/></geometry></collision>
    <visual>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="{r}" length="0.06"/></geometry>
      <material name="tyre"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <visual>
      <geometry><box size="{spoke} 0.064 0.03"/></geometry>
      <material name="spoke"><color rgba="0.85 0.85 0.85 1"/></material>
    </visual>
  </link>
  <joint name="{name}_joint" type="continuous">
    <parent link="body"/>
    <child link="{name}"/>
    <origin xyz="0 {y} 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
"""


_PAYLOAD_RADIUS = 0.05  # m: the payload's collision sphere and the radius its inertia is that of

_PAYLOAD = """
  <link name="payload">
    <inertial>
      <origin xyz="0 0 {z}"/>
      <mass value="{m}"/>
      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>
    </inertial>
    <collision>
      <origin xyz="0 0 {z}"/>
      <geometry><sphere radius="{rho}"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 {z}"/>
      <geometry><sphere radius="{rho}"/></geometry>
      <material name="payload"><color rgba="0.85 0.35 0.10 1"/></material>
    </visual>
  </link>
  <joint name="payload_joint" type="{kind}">
    <parent link="body"/>
    <child link="payload"/>
    <origin xyz="{x0} {y0} {z0}"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
"""


def segway_urdf(m_b, m_w, J_w, a2, c2, A2, B2, C2, r, L, *, payload_mass: float = 0.0,
                payload_offset=(0.0, 0.0, 0.0), payload_swing: bool = False, payload_arm: float = 0.0) -> str:
    """The URDF text of the build (module docstring) from the reference parameters: the root link
    ``body`` (its frame at the axle centre, x forward, z up the body), the continuous joints
    ``left_wheel_joint`` (at y = +L/2) and ``right_wheel_joint`` about ŷ_body, and the payload
    link when ``payload_mass`` > 0. Collision geometry as the module says; visuals (a box body,
    disc wheels with a light spoke, so that they are seen to turn, a sphere payload) for the rerun
    recordings."""
    # The model neglects the wheels' transverse inertia; J_w/2 (a thin disc) is the least a
    # rigid body allows (ixx + izz ≥ iyy), so the build carries that much extra yaw inertia.
    wheels = "".join(_WHEEL.format(name=n, y=y, m_w=m_w, J_w=J_w, it=J_w / 2, r=r, spoke=1.8 * r)
                     for n, y in (("left_wheel", L / 2), ("right_wheel", -L / 2)))
    if payload_mass > 0:
        x0, y0, z0 = payload_offset
        wheels += _PAYLOAD.format(
            m=payload_mass, i=0.4 * payload_mass * _PAYLOAD_RADIUS**2, rho=_PAYLOAD_RADIUS,
            z=-payload_arm if payload_swing else 0.0,
            kind="continuous" if payload_swing else "fixed", x0=x0, y0=y0, z0=z0)
    return _URDF.format(a2=a2, c2=c2, m_b=m_b, A2=A2, B2=B2, C2=C2, body_z=0.45, body_depth=0.25,
                        body_width=0.8 * L, body_height=0.7, wheels=wheels)


def segway_pose(t: np.ndarray, x: np.ndarray, state_names, params: dict) -> RobotPose:
    """The pose of :func:`segway_urdf` along a run, x = [X, Y, θ, v, θ̇, ψ, ψ̇] (by name) at times t:
    the body frame at (X, Y, r) turned by R_z(θ) R_y(ψ); each wheel's joint angle
    q = s/r − (ψ − ψ₀), with s = ∫ (v ∓ θ̇ L/2) dt the travel of its contact point (trapezoidal;
    − for the left wheel at y = +L/2), so the wheels roll without slipping; pushes act at the body's
    COM, (a₂, 0, c₂) in the body frame (as :meth:`PyBulletSegway.push` applies them)."""
    i = {s: k for k, s in enumerate(state_names)}
    r, L = float(params["r"]), float(params["L"])
    X, Y, theta, v, theta_dot, psi = (x[:, i[s]] for s in ("X", "Y", "theta", "v", "theta_dot", "psi"))
    dt = np.diff(np.asarray(t, dtype=np.float64))

    def travel(speed: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])

    spin = psi - psi[0] if len(psi) else psi
    a2, c2 = float(params["a2"]), float(params["c2"])
    forward = a2 * np.cos(psi) + c2 * np.sin(psi)  # R_y(ψ) (a₂, 0, c₂): the COM, then turned by θ
    com = np.column_stack([X + forward * np.cos(theta), Y + forward * np.sin(theta),
                           r - a2 * np.sin(psi) + c2 * np.cos(psi)])
    return RobotPose(translation=np.column_stack([X, Y, np.full(len(X), r)]), quaternion=quat_zyx(theta, psi),
                     joints={"left_wheel_joint": travel(v - 0.5 * L * theta_dot) / r - spin,
                             "right_wheel_joint": travel(v + 0.5 * L * theta_dot) / r - spin},
                     push_point=com)


def _rot(theta: float, psi: float) -> np.ndarray:
    """R = R_z(θ) R_y(ψ): heading, then pitch about the axle."""
    ct, st, cp, sp = math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    rz = np.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return rz @ ry


class PyBulletSegway(Plant):
    """Torque-controlled segway; ``u`` = [left, right] wheel commands, torque K·u per wheel."""

    nx, nu = 7, 2

    def __init__(self, m_b, m_w, J_w, a2, c2, A2, B2, C2, K, r, L, gravity, b, physics_dt: float,
                 friction: float = 1.5, solver_iterations: int = 50, *, payload_mass: float = 0.0,
                 payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0), payload_swing: bool = False,
                 payload_arm: float = 0.0, actuation_delay: float = 0.0):
        """The 13 model parameters (shared/reference/segway.md), physics step [s], wheel–ground
        friction coefficient, solver iterations; then the optional disturbances (module docstring):

        payload_mass [kg] (0: no payload link), payload_offset [m] (the mass, or with
        payload_swing the pivot, in the body frame from the axle centre), payload_swing (a free
        pendulum instead of a rigid mount), payload_arm [m] (pendulum length, > 0 when swinging),
        actuation_delay [s] (a multiple of physics_dt).
        """
        self.K, self.r, self.L, self.b = float(K), float(r), float(L), float(b)
        self.a2, self.c2 = float(a2), float(c2)
        self.physics_dt = physics_dt
        self.payload_mass, self.payload_swing = float(payload_mass), bool(payload_swing)
        self.payload_offset = tuple(float(c) for c in payload_offset)
        self.payload_arm = float(payload_arm)
        if self.payload_mass < 0 or len(self.payload_offset) != 3:
            raise ValueError("payload_mass must be ≥ 0 and payload_offset a 3-vector")
        if self.payload_mass > 0 and self.payload_swing and self.payload_arm <= 0:
            raise ValueError("a swinging payload needs payload_arm > 0")
        self._delay_steps = round(actuation_delay / physics_dt)
        off_grid = abs(self._delay_steps * physics_dt - actuation_delay) > 1e-9 * max(1.0, actuation_delay)
        if self._delay_steps < 0 or off_grid:
            raise ValueError(f"actuation_delay {actuation_delay} s is not a whole number of physics steps "
                             f"of {physics_dt} s")
        self.actuation_delay = self._delay_steps * physics_dt
        self._client = direct_client()
        cl = self._client
        cl.setGravity(0, 0, -gravity)
        cl.setTimeStep(physics_dt)
        cl.setPhysicsEngineParameter(numSolverIterations=solver_iterations)
        self._plane = cl.createMultiBody(0, cl.createCollisionShape(pybullet.GEOM_PLANE))
        cl.changeDynamics(self._plane, -1, lateralFriction=friction, restitution=0.0)
        urdf_text = segway_urdf(m_b, m_w, J_w, a2, c2, A2, B2, C2, r, L, payload_mass=self.payload_mass,
                                payload_offset=self.payload_offset, payload_swing=self.payload_swing,
                                payload_arm=self.payload_arm)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "segway.urdf"
            path.write_text(urdf_text)
            self._body = cl.loadURDF(str(path), flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        joints = {cl.getJointInfo(self._body, j)[1].decode(): j for j in range(cl.getNumJoints(self._body))}
        self._wheels = (joints["left_wheel_joint"], joints["right_wheel_joint"])  # left, right
        # the payload's link index (its joint's child), None without one
        self._payload = joints["payload_joint"] if self.payload_mass > 0 else None
        links = (-1, *self._wheels) if self._payload is None else (-1, *self._wheels, self._payload)
        for link in links:
            cl.changeDynamics(self._body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              lateralFriction=friction, rollingFriction=0.0, spinningFriction=0.0,
                              restitution=0.0, maxJointVelocity=1e3)
        swinging = self.payload_swing and self._payload is not None
        for j in (*self._wheels, self._payload) if swinging else self._wheels:  # passive joints
            cl.setJointMotorControl2(self._body, j, pybullet.VELOCITY_CONTROL, force=0.0)
        self._com_offset = np.array(cl.getDynamicsInfo(self._body, -1)[3])
        self._theta = 0.0
        # commands given but not yet applied, one per physics step (oldest first), and active
        # pushes as [force along f in N, physics steps left]
        self._pending = deque(np.zeros(2) for _ in range(self._delay_steps))
        self._pushes: list[list] = []

    # --- state ---------------------------------------------------------------------------
    def _raw_state(self) -> np.ndarray:
        cl = self._client
        _, quat = cl.getBasePositionAndOrientation(self._body)
        R = np.array(cl.getMatrixFromQuaternion(quat)).reshape(3, 3)
        _, omega = cl.getBaseVelocity(self._body)
        omega = np.asarray(omega)
        ls = [cl.getLinkState(self._body, j, computeLinkVelocity=1, computeForwardKinematics=1)
              for j in self._wheels]
        centre = 0.5 * (np.asarray(ls[0][0]) + np.asarray(ls[1][0]))
        velocity = 0.5 * (np.asarray(ls[0][6]) + np.asarray(ls[1][6]))
        y_body, z_body = R[:, 1], R[:, 2]
        forward = np.cross(y_body, [0.0, 0.0, 1.0])
        forward /= np.linalg.norm(forward)
        heading = math.atan2(forward[1], forward[0])
        pitch = math.atan2(z_body @ forward, z_body[2])
        return np.array([centre[0], centre[1], heading, velocity @ forward, omega[2], pitch, omega @ y_body])

    def state(self) -> np.ndarray:
        x = self._raw_state()
        # Unwrap the heading against the last reading so Δθ over a step has no 2π jumps.
        x[2] = self._theta + ((x[2] - self._theta + math.pi) % (2 * math.pi) - math.pi)
        return x

    def reset(self, x: np.ndarray) -> None:
        X, Y, theta, v, theta_dot, psi, psi_dot = (float(a) for a in x)
        cl = self._client
        R = _rot(theta, psi)
        axle = np.array([X, Y, self.r])
        com = axle + R @ self._com_offset
        omega = np.array([0.0, 0.0, theta_dot]) + psi_dot * R[:, 1]
        forward = np.array([math.cos(theta), math.sin(theta), 0.0])
        v_com = v * forward + np.cross(omega, com - axle)
        cl.resetBasePositionAndOrientation(self._body, com.tolist(), _quat_from_matrix(R))
        cl.resetBaseVelocity(self._body, v_com.tolist(), omega.tolist())
        for j, side in zip(self._wheels, (-1.0, 1.0)):
            wheel_speed = (v + side * theta_dot * self.L / 2) / self.r - psi_dot
            cl.resetJointState(self._body, j, 0.0, wheel_speed)
        if self.payload_swing and self._payload is not None:
            # hanging straight down in the world, not rotating in the world (q + ψ = 0, q̇ + ψ̇ = 0)
            cl.resetJointState(self._body, self._payload, -psi, -psi_dot)
        self._theta = theta
        self._pending = deque(np.zeros(2) for _ in range(self._delay_steps))
        self._pushes = []

    # --- stepping --------------------------------------------------------------------------
    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64).reshape(2)
        cl, body, wheels = self._client, self._body, list(self._wheels)
        damping = self.b * self.r
        for _ in range(substeps_for(period, self.physics_dt)):
            applied = u
            if self._delay_steps:
                self._pending.append(u)
                applied = self._pending.popleft()
            # torque = K·command − b·r·q̇ per wheel, both wheels' states read and commands sent in one call each
            (_, q_dot_left, _, _), (_, q_dot_right, _, _) = cl.getJointStates(body, wheels)
            torques = [float(self.K * applied[0] - damping * q_dot_left),
                       float(self.K * applied[1] - damping * q_dot_right)]
            cl.setJointMotorControlArray(body, wheels, pybullet.TORQUE_CONTROL, forces=torques)
            if self._pushes:
                self._apply_pushes()
            cl.stepSimulation()
        x = self.state()
        self._theta = x[2]
        return x

    def body_touches_ground(self) -> bool:
        """True when the body's collision box, or the payload's sphere if there is one, is in
        contact with the plane (a fall either way; the wheels are not counted)."""
        cl = self._client
        if len(cl.getContactPoints(self._body, self._plane, linkIndexA=-1)) > 0:
            return True
        return self._payload is not None and len(cl.getContactPoints(self._body, self._plane,
                                                                     linkIndexA=self._payload)) > 0

    # --- disturbances ----------------------------------------------------------------------
    def push(self, impulse: float, duration: float = 0.1) -> None:
        """Push the body at its COM along the forward direction f = ŷ_body × ẑ (normalised,
        re-evaluated every physics step; negative: backward): a force of impulse/duration [N]
        during the next round(duration/physics_dt) physics steps, whatever step() calls they
        fall in, so the impulse delivered is ``impulse`` [N·s]. Pushes add up; reset() cancels them.
        """
        if duration <= 0:
            raise ValueError("push duration must be > 0")
        n = max(1, round(duration / self.physics_dt))
        self._pushes.append([float(impulse) / (n * self.physics_dt), n])

    def _apply_pushes(self) -> None:
        cl = self._client
        com, quat = cl.getBasePositionAndOrientation(self._body)
        y_body = np.array(cl.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 1]
        forward = np.cross(y_body, [0.0, 0.0, 1.0])
        forward /= np.linalg.norm(forward)
        force = sum(f for f, _ in self._pushes) * forward
        cl.applyExternalForce(self._body, -1, force.tolist(), list(com), pybullet.WORLD_FRAME)
        for push in self._pushes:
            push[1] -= 1
        self._pushes = [push for push in self._pushes if push[1] > 0]

    # --- read-outs beyond the state ----------------------------------------------------------
    def swing_angle(self) -> tuple[float, float]:
        """The swinging payload's joint angle q [rad] relative to the body (about ŷ_body; 0 = arm
        along −ẑ_body) and its rate q̇ [rad/s]. The arm's angle from the world vertical is q + ψ;
        positive moves the mass backward (−f)."""
        if not (self.payload_swing and self._payload is not None):
            raise AttributeError("this build has no swinging payload")
        q, q_dot = self._client.getJointState(self._body, self._payload)[:2]
        return float(q), float(q_dot)

    def total_mass(self) -> float:
        """The multibody's mass [kg]: body, wheels and payload, as PyBullet holds it."""
        cl = self._client
        return float(sum(cl.getDynamicsInfo(self._body, link)[0] for link in range(-1, cl.getNumJoints(self._body))))

    def linear_momentum(self) -> np.ndarray:
        """Σ mᵢ·vᵢ over the links' COM velocities [kg·m/s], world frame (3,)."""
        cl = self._client
        p = cl.getDynamicsInfo(self._body, -1)[0] * np.asarray(cl.getBaseVelocity(self._body)[0])
        for link in range(cl.getNumJoints(self._body)):
            v = cl.getLinkState(self._body, link, computeLinkVelocity=1)[6]
            p = p + cl.getDynamicsInfo(self._body, link)[0] * np.asarray(v)
        return p

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None


def _quat_from_matrix(R: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return [x, y, z, w]
