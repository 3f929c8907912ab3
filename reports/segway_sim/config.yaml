# The settings behind reports/segway_sim: the composed config of `python -m pipeline stage=report system=segway_sim` (written by it; do not edit).
stage:
  name: report
  description: figures, report.md and metrics.json
  chain: []
system:
  name: segway_sim
  model: pipeline.systems.segway.Segway
  params:
    m_b: 44.798
    m_w: 2.485
    J_w: 0.055936595310797
    a2: -0.02322718759275
    c2: 0.166845864363019
    A2: 3.604960049044268
    B2: 3.836289730154863
    C2: 1.069672194414735
    K: 1.261650363363571
    r: 0.195
    L: 0.5
    gravity: 9.81
    b: 1.225479467549329
  states: null
  inputs: null
  angle_states: null
  plant: pipeline.plants.pybullet_segway.PyBulletSegway
  plant_args: {}
  sensor_noise_std: []
  physics_dt: 0.001
  report: stages.report_segway
  residual_gp: false
  datasets:
    goals:
      'n': 1000
      period: 0.05
      method: mpc_task
      design: uniform
      variance_initial: 4
      variance_rollout_s: null
      state_low: null
      state_high: null
      input_low: null
      input_high: null
      exploration_std:
      - 0.3
      - 0.3
      exploration_correlation_s: null
      gp_inputs:
      - theta
      - v
      - theta_dot
      - psi
      - psi_dot
      - u_left
      - u_right
      gp_outputs:
      - theta
      - v
      - theta_dot
      - psi
      - psi_dot
      cluster: agglomerative
      n_clusters: 180
      variance_pilot: 40
      sparse_gp: false
  phase: null
  closed_loop:
    dataset: goals
    x0:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.138324423615
    - 0.0
    duration_s: 60.0
    target:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.138324423615
    - 0.0
    kind: goals
    task_args: {}
    tolerance: null
    goals:
    - - 3.0
      - 0.0
    - - 3.0
      - 3.0
    - - 0.0
      - 1.5
    - - -2.0
      - -1.0
    - - 0.0
      - 0.0
    goal_radius: 1.0
    goal_lookahead: 1.0
    position:
    - X
    - 'Y'
    pitch: psi
    fall_pitch_limit: 0.6
    stop_at_last_goal: true
    final_radius: null
    models:
    - gp
    - gp_affine
    - gp_select
    - affine
    - gp_tight
    - nominal
    true_model_substeps: 5
  logs: null
  twin: null
  robustness: null
  offline: null
  robot:
    urdf: pipeline.plants.pybullet_segway.segway_urdf
    pose: pipeline.plants.pybullet_segway.segway_pose
    base: {}
    joints: {}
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
  horizon: 40
  Q:
  - 10.0
  - 10.0
  - 0.0
  - 0.0
  - 10.0
  - 1.0
  - 10.0
  R:
  - 0.1
  - 0.1
  Q_f:
  - 1000.0
  - 1000.0
  - 0.0
  - 1.0
  - 100.0
  - 100.0
  - 200.0
  x_lo: null
  x_hi: null
  u_lo:
  - -6.0
  - -6.0
  u_hi:
  - 6.0
  - 6.0
  trust_u: null
  trust_x: null
  first_step_iterations: 3
  candidate: shifted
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
    x_lo:
    - -.inf
    - -.inf
    - -.inf
    - -.inf
    - -.inf
    - -0.161675576385
    - -.inf
    x_hi:
    - .inf
    - .inf
    - .inf
    - .inf
    - .inf
    - 0.438324423615
    - .inf
    bound_weight: 1000.0
paths:
  data: data
  reports: reports
  collect_from: null
report:
  dpi: 120
  rerun: true
  sweep: data/segway_curve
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
