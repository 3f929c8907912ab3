# @package _global_
# Seed spread of the pendulum results: the whole chain (collect..evaluate) for 10 new seeds,
# each into data/pendulum_seeds/seed_<n>/, two jobs at a time.
#   python -m pipeline +experiment=pendulum_seeds
defaults:
  - override /stage: all
  - override /system: pendulum
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

paths:
  data: data/pendulum_seeds/seed_${seed}

# Jobs run side by side (the local launcher: two at once): each job's fits and closed loops then stay in one process.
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

# The true-model run does not depend on the seed (same x0, no data): run it once, in the main chain.
system:
  closed_loop:
    models: [gp, gp_affine, gp_select, affine]
