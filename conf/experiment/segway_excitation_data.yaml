# @package _global_
# The segway goal data (segway_goal_data.yaml: the nominal MPC driving the goal sequence for 50 s,
# 10 seeds) with a designed excitation instead of white input noise: a stationary AR(1) of std 0.2
# per wheel and correlation time 0.1 s, so the exploration's power sits below ~1.6 Hz, where the
# pitch dynamics answer (white noise of std 0.3 spreads it up to the 10 Hz Nyquist rate of the
# 20 Hz control). Into data/segway_excitation/collect/seed_<seed>/; then
# +experiment=segway_excitation_curve. (At std 0.3 a correlated excitation made the MPC fall.)
defaults:
  - segway_goal_data

paths:
  data: data/segway_excitation/collect/seed_${seed}

system:
  datasets:
    goals:
      exploration_std: [0.2, 0.2]
      exploration_correlation_s: 0.1

hydra:
  sweep:
    dir: data/segway_excitation/collect/.hydra
