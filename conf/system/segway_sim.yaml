# Ninebot segway in simulation (shared/reference/segway.md). State x = [X, Y, theta, v,
# theta_dot, psi, psi_dot] (see pipeline/systems/segway.py); inputs [u_left, u_right] are wheel
# commands, torque = K*u (K = 1.26 N*m per unit), bounded |u| <= 6 as in the paper.
defaults:
  - /mpc@_global_.mpc: segway_sim   # the MPC tuning this system uses (mpc=<name> picks another)
  - /segway@params: ninebot    # the 13 physical parameters, shared with segway_hw
  - /segway@robot: robot       # the URDF and pose of the recordings' 3D view
  - _self_

name: segway_sim
model: pipeline.systems.segway.Segway
plant: pipeline.plants.pybullet_segway.PyBulletSegway   # or: analytic (RK4 of the reference model at physics_dt)
report: stages.report_segway
physics_dt: 1.0e-3     # s: 1 kHz physics, control at 20 Hz
datasets:
  goals:               # ~50 s of the nominal MPC driving the goal sequence, input noise for exploration
    n: 1000
    period: 0.05
    method: mpc_task
    exploration_std: [0.3, 0.3]
    gp_inputs: [theta, v, theta_dot, psi, psi_dot, u_left, u_right]
    gp_outputs: [theta, v, theta_dot, psi, psi_dot]   # X, Y: midpoint kinematics from v, theta
    cluster: agglomerative
    n_clusters: 180
closed_loop:
  kind: goals
  dataset: goals
  x0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.1383244236150, 0.0]
  target: [0.0, 0.0, 0.0, 0.0, 0.0, 0.1383244236150, 0.0]   # (X, Y) replaced by the current goal
  goals: [[3.0, 0.0], [3.0, 3.0], [0.0, 1.5], [-2.0, -1.0], [0.0, 0.0]]
  goal_radius: 1.0
  goal_lookahead: 1.0        # m: the reference is a carrot at most this far toward the goal
  pitch: psi                 # the fall is measured on the body pitch
  fall_pitch_limit: 0.6      # rad from psi_eq; the body touching the ground is a fall too
  duration_s: 60.0
  models: [gp, gp_affine, gp_select, affine, gp_tight, nominal]   # affine: least squares on the same points; gp_tight: mpc.tightened
  true_model_substeps: 5
