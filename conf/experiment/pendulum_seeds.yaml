# @package _global_
# Seed spread of the pendulum results: the whole chain (collect..evaluate) for 10 new seeds,
# each into data/pendulum_seeds/seed_<n>/, two jobs at a time.
#   python -m pipeline +experiment=pendulum_seeds
defaults:
  - override /stage: all
  - override /system: pendulum
  - override /hydra/launcher: joblib

paths:
  data: data/pendulum_seeds/seed_${seed}

# Two jobs run at once (the launcher's n_jobs): each job's fits and closed loops then stay in one process.
workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/pendulum_seeds/.hydra
  sweeper:
    params:
      seed: range(1,11)
  launcher:
    n_jobs: 2

# The true-model run does not depend on the seed (same x0, no data): run it once, in the main chain.
system:
  closed_loop:
    models: [gp, gp_affine, affine]
