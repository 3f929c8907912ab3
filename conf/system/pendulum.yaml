# Inverted pendulum (shared/reference/pendulum.md): theta = 0 upright, u a torque in N*m.
defaults:
  - /mpc@_global_.mpc: pendulum   # the MPC tuning this system uses (mpc=<name> picks another)
  - _self_

name: pendulum
model: pipeline.systems.pendulum.Pendulum          # the analytic model, built with params
plant: pipeline.plants.pybullet_pendulum.PyBulletPendulum   # or: analytic (RK4 of the model at physics_dt)
report: stages.report_pendulum                      # the paper's Figs. 2-3
physics_dt: 1.0e-4     # s; every hold period must be a multiple
params:
  mass: 0.25
  length: 0.5
  gravity: 9.81
robot:                 # the recordings' 3D view: the plant's URDF, the pivot 0.6 m up, hinge = theta
  urdf: pipeline.plants.pybullet_pendulum.pendulum_urdf
  base: {z: 0.6}
  joints: {hinge: theta}
datasets:
  phase:               # paper Fig. 2: 37 unactuated one-step samples of 0.01 s
    n: 37
    period: 0.01
    state_low: [-3.141592653589793, -5.0]
    state_high: [3.141592653589793, 5.0]
    input_low: [0.0]
    input_high: [0.0]
    gp_inputs: [theta, theta_dot]
    cluster: passthrough   # the segway uses agglomerative clustering
    n_clusters: null
  swingup:             # paper Fig. 3: 34 actuated samples at the control period
    n: 34
    period: 0.05
    design: uniform    # uniform (the paper's) | sobol | lhs (space-filling) | variance (sequential): reports/ablations compares them
    variance_initial: 4      # design variance: 4 uniform draws, then each next sample where the GP knows least
    variance_rollout_s: 3.0  # along its MPC's plans over 3 s of imagined swing-up (upright by 2.4 s)
    state_low: [-3.141592653589793, -5.0]
    state_high: [3.141592653589793, 5.0]
    input_low: [-0.6]
    input_high: [0.6]
    gp_inputs: [theta, theta_dot, u]
    cluster: passthrough
    n_clusters: null
phase:
  dataset: phase
  grid: 100
  low: [-3.141592653589793, -5.0]
  high: [3.141592653589793, 5.0]
  input: [0.0]
closed_loop:
  dataset: swingup
  x0: [-3.141592653589793, 0.0]
  duration_s: 6.0
  target: [0.0, 0.0]
  tolerance: [0.05, 0.2]     # upright: |wrap(theta)| < 0.05 rad, |theta_dot| < 0.2 rad/s, held to the end
  models: [gp, gp_affine, gp_select, affine, "true"]   # affine: least squares on the same points (the baseline the GP must beat)
  true_model_substeps: 5
