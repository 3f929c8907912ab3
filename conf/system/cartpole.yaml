# Cart-pole (shared/reference/cartpole.md), the third system, added through its own files only:
# x = [p, p_dot, theta, theta_dot] (theta = 0 upright, +pi hanging), u = [F] in N, |F| <= 10.
# Task: swing up from hanging at rest and balance, the cart on a +-2 m rail, from ~6 s of
# uniform random one-step samples.
defaults:
  - /mpc@_global_.mpc: cartpole
  - _self_

name: cartpole
model: pipeline.systems.cartpole.CartPole                 # the true model, built with params
plant: pipeline.plants.pybullet_cartpole.PyBulletCartPole  # URDF written from params; or: analytic
physics_dt: 1.0e-3
params:
  cart_mass: 0.5
  pole_mass: 0.5
  pole_length: 0.5
  friction: 0.1
  gravity: 9.82
robot:                 # the recordings' 3D view: the plant's URDF, slider = p, hinge = theta
  urdf: pipeline.plants.pybullet_cartpole.cartpole_urdf
  joints: {slider: p, hinge: theta}
datasets:
  swingup:                   # uniform random one-step samples at the control period
    n: 120
    period: 0.05
    state_low: [-2.0, -3.0, -3.141592653589793, -8.0]
    state_high: [2.0, 3.0, 3.141592653589793, 8.0]
    input_low: [-10.0]
    input_high: [10.0]
    gp_inputs: [p_dot, theta, theta_dot, F]   # the cart's position does not enter the dynamics
    cluster: passthrough
    n_clusters: null
closed_loop:
  dataset: swingup
  x0: [0.0, 0.0, 3.141592653589793, 0.0]
  target: [0.0, 0.0, 0.0, 0.0]
  tolerance: [2.0, 100.0, 0.05, 0.2]   # upright (|wrap(theta)| < 0.05, |theta_dot| < 0.2) on the rail, held to the end
  duration_s: 6.0
  models: [gp, gp_affine, gp_select, affine, "true"]
  true_model_substeps: 5
