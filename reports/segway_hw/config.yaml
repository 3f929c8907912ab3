# The settings behind reports/segway_hw: the composed config of `python -m pipeline stage=report system=segway_hw` (written by it; do not edit).
stage:
  name: report
  description: figures, report.md and metrics.json
  chain: []
system:
  name: segway_hw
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
  plant_args:
    payload_mass: 2.0
    payload_offset:
    - 0.0
    - 0.2
    - 0.3
    payload_swing: false
    payload_arm: 0.0
    actuation_delay: 0.01
  sensor_noise_std:
  - 0.001
  - 0.001
  - 0.001
  - 0.005
  - 0.002
  - 0.001
  - 0.005
  physics_dt: 0.001
  report: stages.report_segway
  residual_gp: true
  datasets:
    move_forward:
      'n': 100000
      period: 0.05
      method: logs
      design: uniform
      variance_initial: 4
      variance_rollout_s: null
      state_low: null
      state_high: null
      input_low: null
      input_high: null
      exploration_std: null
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
      n_clusters: 130
      variance_pilot: 40
      sparse_gp: false
    robustness:
      'n': 100000
      period: 0.05
      method: logs
      design: uniform
      variance_initial: 4
      variance_rollout_s: null
      state_low: null
      state_high: null
      input_low: null
      input_high: null
      exploration_std: null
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
      n_clusters: 100
      variance_pilot: 40
      sparse_gp: false
  phase: null
  closed_loop:
    dataset: move_forward
    x0:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.138324423615
    - 0.0
    duration_s: 15.0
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
    goal_radius: 0.5
    goal_lookahead: 0.6
    position:
    - X
    - 'Y'
    pitch: psi
    fall_pitch_limit: 0.6
    stop_at_last_goal: false
    final_radius: 0.3
    models:
    - gp
    - gp_affine
    - gp_select
    - affine
    - gp_residual
    - gp_tight
    - nominal
    true_model_substeps: 5
  logs:
    files:
    - data/segway_hw/logs/twin_bag
    time_column: t
    time_scale: 1.0
    signals:
      X:
        column: X
        topic: /segway/state
        field: data
        index: 0
        scale: 1.0
      'Y':
        column: 'Y'
        topic: /segway/state
        field: data
        index: 1
        scale: 1.0
      theta:
        column: theta
        topic: /segway/state
        field: data
        index: 2
        scale: 1.0
      v:
        column: v
        topic: /segway/state
        field: data
        index: 3
        scale: 1.0
      theta_dot:
        column: theta_dot
        topic: /segway/state
        field: data
        index: 4
        scale: 1.0
      psi:
        column: psi
        topic: /segway/state
        field: data
        index: 5
        scale: 1.0
      psi_dot:
        column: psi_dot
        topic: /segway/state
        field: data
        index: 6
        scale: 1.0
      u_left:
        column: u_left
        topic: /segway/cmd
        field: data
        index: 0
        scale: 1.0
      u_right:
        column: u_right
        topic: /segway/cmd
        field: data
        index: 1
        scale: 1.0
    command_latency_s: 0.01
    commands: average
    split_gap_s: 0.2
    max_gap_s: 2.0
    plausible:
      X:
      - -100.0
      - 100.0
      'Y':
      - -100.0
      - 100.0
      theta:
      - -1000.0
      - 1000.0
      v:
      - -5.0
      - 5.0
      theta_dot:
      - -10.0
      - 10.0
      psi:
      - -1.2
      - 1.5
      psi_dot:
      - -20.0
      - 20.0
      u_left:
      - -6.5
      - 6.5
      u_right:
      - -6.5
      - 6.5
  twin:
    log_duration_s: 60.0
    log_goals:
    - - 3.0
      - 0.0
    - - 3.0
      - 2.0
    - - 0.0
      - 2.0
    - - 0.0
      - 0.0
    exploration_std:
    - 0.3
    - 0.3
    command_latency_s: 0.002
    outputs:
    - twin.csv
    - twin_bag
  robustness:
    dataset: robustness
    plant_args:
      payload_mass: 4.0
      payload_offset:
      - 0.0
      - 0.2
      - 0.5
      payload_swing: true
      payload_arm: 0.3
    push_times:
    - 2.0
    - 5.0
    - 8.0
    - 11.0
    - 14.0
    push_impulse: 30.0
    push_duration: 0.1
    duration_s: 17.0
    recovery_window_s: 1.0
    impulse_sweep:
    - 10.0
    - 20.0
    - 25.0
    - 30.0
    - 35.0
    - 40.0
    - 50.0
    - 60.0
    models:
    - gp
    - gp_affine
    - gp_select
    - affine
    - gp_residual
    - gp_tight
    - nominal
  offline:
    files:
    - data/segway_hw/logs/heldout.csv
    datasets: []
    horizons:
    - 1
    - 5
    - 20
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
  sweep: null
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
