# The settings behind reports/pendulum: the composed config of `python -m pipeline stage=report system=pendulum` (written by it; do not edit).
stage:
  name: report
  description: figures, report.md and metrics.json
  chain: []
system:
  name: pendulum
  model: pipeline.systems.pendulum.Pendulum
  params:
    mass: 0.25
    length: 0.5
    gravity: 9.81
  states: null
  inputs: null
  angle_states: null
  plant: pipeline.plants.pybullet_pendulum.PyBulletPendulum
  plant_args: {}
  sensor_noise_std: []
  physics_dt: 0.0001
  report: stages.report_pendulum
  residual_gp: false
  datasets:
    phase:
      'n': 37
      period: 0.01
      method: uniform
      design: uniform
      variance_initial: 4
      variance_rollout_s: null
      state_low:
      - -3.141592653589793
      - -5.0
      state_high:
      - 3.141592653589793
      - 5.0
      input_low:
      - 0.0
      input_high:
      - 0.0
      exploration_std: null
      exploration_correlation_s: null
      gp_inputs:
      - theta
      - theta_dot
      gp_outputs: null
      cluster: passthrough
      n_clusters: null
      variance_pilot: 40
      sparse_gp: false
    swingup:
      'n': 34
      period: 0.05
      method: uniform
      design: uniform
      variance_initial: 4
      variance_rollout_s: 3.0
      state_low:
      - -3.141592653589793
      - -5.0
      state_high:
      - 3.141592653589793
      - 5.0
      input_low:
      - -0.6
      input_high:
      - 0.6
      exploration_std: null
      exploration_correlation_s: null
      gp_inputs:
      - theta
      - theta_dot
      - u
      gp_outputs: null
      cluster: passthrough
      n_clusters: null
      variance_pilot: 40
      sparse_gp: false
  phase:
    dataset: phase
    grid: 100
    low:
    - -3.141592653589793
    - -5.0
    high:
    - 3.141592653589793
    - 5.0
    input:
    - 0.0
  closed_loop:
    dataset: swingup
    x0:
    - -3.141592653589793
    - 0.0
    duration_s: 6.0
    target:
    - 0.0
    - 0.0
    kind: hold
    task_args: {}
    tolerance:
    - 0.05
    - 0.2
    goals: null
    goal_radius: 1.0
    goal_lookahead: null
    position:
    - X
    - 'Y'
    pitch: null
    fall_pitch_limit: null
    stop_at_last_goal: true
    final_radius: null
    models:
    - gp
    - gp_affine
    - gp_select
    - affine
    - 'true'
    true_model_substeps: 5
  logs: null
  twin: null
  robustness: null
  offline: null
  robot:
    urdf: pipeline.plants.pybullet_pendulum.pendulum_urdf
    pose: null
    base:
      z: 0.6
    joints:
      hinge: theta
model:
  restarts: 5
  max_iter: 200
  noise_floor: 1.0e-08
  noise_init: 0.0001
  periodic_period: 6.283185307179586
  threads: 1
  workers: 2
  engine: closed_form
  affine_ridge: 1.0e-06
  mean: constant
  affine_mean_gp: true
  gp_affine_mean: affine
  residual_mean: affine
  mean_prior_std: 10.0
  gp_select: true
  select_min_left_out: 20
  select_loo: true
  select_fallback: gp_affine
  lengthscale_bounds:
    constant: null
    affine:
    - 0.1
    - .inf
    least_squares:
    - 0.1
    - 1.0
  lengthscale_prior:
    constant: null
    affine: null
    least_squares: null
  sparse_hypers: bound
  sparse_max_iter: 50
  sparse_exact_check: 500
mpc:
  horizon: 30
  Q:
  - 1.0
  - 0.1
  R:
  - 0.01
  Q_f:
  - 100.0
  - 10.0
  x_lo: null
  x_hi: null
  u_lo:
  - -0.6
  u_hi:
  - 0.6
  trust_u: 1.0
  trust_x: null
  first_step_iterations: 10
  candidate: rollout
  qp_form: condensed
  qp:
    eps_abs: 1.0e-06
    eps_rel: 1.0e-06
    max_iter: 20000
    polish: true
    polish_refine_iter: 10
    check_termination: 10
    adaptive_rho_interval: 25
  state_bound_weight: null
  tightened:
    sigmas: 2.0
    feedback: true
    x_lo: null
    x_hi: null
    bound_weight: 1000.0
paths:
  data: data
  reports: reports
  collect_from: null
report:
  dpi: 120
  rerun: true
  sweep: data/pendulum_seeds
  site_order:
  - pendulum
  - segway_sim
  - segway_hw
ablations:
  pendulum_curve: data/pendulum_curve
  pendulum_designs: data/pendulum_designs
  push_sweep: data/segway_hw_pushes
  segway_curve: data/segway_curve
  segway_curve_system: segway_sim
  segway_excitation: data/segway_excitation
  segway_selection: data/segway_selection
  push_system: segway_hw
  success_target: 0.9
seed: 0
workers: 2
resume: false
