# The hardware path: the pipeline fed by robot logs (data/segway_hw/logs/, git-tracked).
# No real log ships with the project: the logs are recorded from a simulated twin
# (`python -m pipeline stage=twin_logs system=segway_hw`): the PyBullet segway carrying an
# unmodelled 2 kg weight off centre, with sensor noise and a 10 ms actuation delay, at 20 Hz.
# The same twin is the plant the learned controller is then tested on.
defaults:
  - /mpc@_global_.mpc: segway_hw   # the MPC tuning this system uses (mpc=<name> picks another)
  - /segway@params: ninebot
  - /segway@robot: robot      # the URDF and pose of the recordings' 3D view
  - _self_

name: segway_hw
model: pipeline.systems.segway.Segway   # the nominal model (what the twin's payload is unknown to)
plant: pipeline.plants.pybullet_segway.PyBulletSegway
plant_args:                               # the twin: what the robot carries and how it acts
  payload_mass: 2.0
  payload_offset: [0.0, 0.20, 0.30]       # m, body frame from the axle: ahead, left (off centre), up
  payload_swing: false
  payload_arm: 0.0
  actuation_delay: 0.01                   # s
sensor_noise_std: [0.001, 0.001, 0.001, 0.005, 0.002, 0.001, 0.005]   # per state, SI units (encoders + IMU)
physics_dt: 1.0e-3
report: stages.report_segway
residual_gp: true                         # also learn the nominal model's residual (closed-loop model gp_residual)
twin:                                     # stage=twin_logs: the logger on that plant
  log_duration_s: 60.0
  log_goals: [[3.0, 0.0], [3.0, 2.0], [0.0, 2.0], [0.0, 0.0]]   # a loop: forward, left turns
  exploration_std: [0.3, 0.3]
  command_latency_s: 0.002
  outputs: [twin.csv, twin_bag]           # under <paths.data>/segway_hw/logs/ (git-tracked there for paths.data=data)
logs:
  files: [data/segway_hw/logs/twin_bag]   # a ROS 2 bag; the CSV holds the same log
  time_column: t
  time_scale: 1.0
  signals:
    X: {column: X, topic: /segway/state, field: data, index: 0}
    Y: {column: Y, topic: /segway/state, field: data, index: 1}
    theta: {column: theta, topic: /segway/state, field: data, index: 2}
    v: {column: v, topic: /segway/state, field: data, index: 3}
    theta_dot: {column: theta_dot, topic: /segway/state, field: data, index: 4}
    psi: {column: psi, topic: /segway/state, field: data, index: 5}
    psi_dot: {column: psi_dot, topic: /segway/state, field: data, index: 6}
    u_left: {column: u_left, topic: /segway/cmd, field: data, index: 0}
    u_right: {column: u_right, topic: /segway/cmd, field: data, index: 1}
  command_latency_s: 0.01
  split_gap_s: 0.2
  max_gap_s: 2.0
  plausible:
    X: [-100.0, 100.0]
    Y: [-100.0, 100.0]
    theta: [-1000.0, 1000.0]
    v: [-5.0, 5.0]
    theta_dot: [-10.0, 10.0]
    psi: [-1.2, 1.5]
    psi_dot: [-20.0, 20.0]
    u_left: [-6.5, 6.5]
    u_right: [-6.5, 6.5]
offline:                       # stage=offline: open-loop prediction errors before closing the loop
  # A held-out log the fit never sees: the same twin, another seed (sensor and exploration noise)
  # and other goals, 30 s (`python -m pipeline stage=twin_logs system=segway_hw seed=1
  # 'system.twin.outputs=[heldout.csv]' 'system.twin.log_goals=[[2.0,-1.0],[0.0,-2.0],[0.0,0.0]]'
  # system.twin.log_duration_s=30`). Read with system.logs' mapping; every method: logs dataset scored.
  files: [data/segway_hw/logs/heldout.csv]
  horizons: [1, 5, 20]         # steps of 0.05 s: one step, 0.25 s, 1 s open loop
datasets:
  move_forward:                # paper Fig. 5: 130 points
    n: 100000
    period: 0.05
    method: logs
    gp_inputs: [theta, v, theta_dot, psi, psi_dot, u_left, u_right]
    gp_outputs: [theta, v, theta_dot, psi, psi_dot]
    cluster: agglomerative
    n_clusters: 130
  robustness:                  # paper Figs. 6-7: 100 points from the same logs (2 kg fixed weight)
    n: 100000
    period: 0.05
    method: logs
    gp_inputs: [theta, v, theta_dot, psi, psi_dot, u_left, u_right]
    gp_outputs: [theta, v, theta_dot, psi, psi_dot]
    cluster: agglomerative
    n_clusters: 100
robustness:                    # test: a 4 kg weight off centre, free to swing; five pushes
  dataset: robustness
  plant_args:                              # replace the twin's payload:
    payload_mass: 4.0
    payload_offset: [0.0, 0.2, 0.5]        # pivot, body frame from the axle (m): left of centre, high
    payload_swing: true
    payload_arm: 0.3
  push_times: [2.0, 5.0, 8.0, 11.0, 14.0]  # s
  push_impulse: 30.0                       # N*s, perpendicular to the wheel axis (forward)
  push_duration: 0.1
  duration_s: 17.0
  recovery_window_s: 1.0
  impulse_sweep: [10.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0, 60.0]
  models: [gp, gp_affine, gp_select, affine, gp_residual, gp_tight, nominal]
closed_loop:                   # move forward 3 m, stabilise there
  kind: goals
  dataset: move_forward
  x0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.1383244236150, 0.0]
  target: [0.0, 0.0, 0.0, 0.0, 0.0, 0.1383244236150, 0.0]
  goals: [[3.0, 0.0]]
  goal_radius: 0.5
  goal_lookahead: 0.6          # m: gentler than segway_sim; the nominal MPC fell on the twin at 1.0 with sensor noise
  pitch: psi                 # the fall is measured on the body pitch
  fall_pitch_limit: 0.6
  stop_at_last_goal: false
  final_radius: 0.3
  duration_s: 15.0
  models: [gp, gp_affine, gp_select, affine, gp_residual, gp_tight, nominal]
  true_model_substeps: 5
