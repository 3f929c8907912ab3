# The settings behind reports/cartpole: the composed config of `python -m pipeline stage=report system=cartpole` (written by it; do not edit).
stage:
  name: report
  description: figures, report.md and metrics.json
  chain: []
system:
  name: cartpole
  model: pipeline.systems.cartpole.CartPole
  params:
    cart_mass: 0.5
    pole_mass: 0.5
    pole_length: 0.5
    friction: 0.1
    gravity: 9.82
  states: null
  inputs: null
  angle_states: null
  plant: pipeline.plants.pybullet_cartpole.PyBulletCartPole
  plant_args: {}
  sensor_noise_std: []
  physics_dt: 0.001
  report: stages.report_generic
  residual_gp: false
  datasets:
    swingup:
      'n': 120
      period: 0.05
      method: uniform
      design: uniform
      variance_initial: 4
      variance_rollout_s: null
      state_low:
      - -2.0
      - -3.0
      - -3.141592653589793
      - -8.0
      state_high:
      - 2.0
      - 3.0
      - 3.141592653589793
      - 8.0
      input_low:
      - -10.0
      input_high:
      - 10.0
      exploration_std: null
      exploration_correlation_s: null
      gp_inputs:
      - p_dot
      - theta
      - theta_dot
      - F
      gp_outputs: null
      cluster: passthrough
      n_clusters: null
      variance_pilot: 40
      sparse_gp: false
  phase: null
  closed_loop:
    dataset: swingup
    x0:
    - 0.0
    - 0.0
    - 3.141592653589793
    - 0.0
    duration_s: 6.0
    target:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    kind: hold
    task_args: {}
    tolerance:
    - 2.0
    - 100.0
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
    urdf: pipeline.plants.pybullet_cartpole.cartpole_urdf
    pose: null
    base: {}
    joints:
      slider: p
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
  horizon: 20
  Q:
  - 5.0
  - 0.1
  - 10.0
  - 0.1
  R:
  - 0.01
  Q_f:
  - 5.0
  - 0.1
  - 10.0
  - 0.1
  x_lo: null
  x_hi: null
  u_lo:
  - -10.0
  u_hi:
  - 10.0
  trust_u: 3.0
  trust_x: null
  first_step_iterations: 10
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
