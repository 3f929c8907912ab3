# @package _global_
# Swing-up success against the number of random actuated samples n, over seeds (reports/ablations/):
# the chain collect..evaluate for every (n, seed), each into data/pendulum_curve/n_<n>/seed_<seed>/
# (new data, fit restarts and closed loop per seed). The DAG runs this reduced grid (5 n x 20 seeds,
# CI's budget); the full grid (8 n x 20 seeds) is one command:
#   python -m pipeline +experiment=pendulum_data_curve '~system.datasets.phase' \
#     'system.datasets.swingup.n=6,8,10,12,16,20,26,34'
# then `python -m pipeline stage=ablations`. '~system.datasets.phase' leaves out the unactuated
# phase-plot data, which the swing-up does not use (it halves the fit time).
defaults:
  - override /stage: all
  - override /system: pendulum
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

stage:
  chain: [collect, cluster, fit, evaluate]

paths:
  data: data/pendulum_curve/n_${system.datasets.swingup.n}/seed_${seed}

system:
  phase: null
  closed_loop:
    models: [gp, gp_affine, gp_select, affine]   # the true model does not depend on the data

# Jobs run side by side (the local launcher: two at once): each job's fits and closed loops then stay in one process.
workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/pendulum_curve/.hydra
  sweeper:
    params:
      system.datasets.swingup.n: 6,8,12,20,34
      seed: range(0,20)
