# @package _global_
# The data of the segway goal-task curve over seeds (reports/ablations/): per seed, the main run's
# collection (the nominal MPC driving the goals with exploration noise, 1000 transitions) with that
# seed's noise, into data/segway_curve/collect/seed_<seed>/; +experiment=segway_goal_curve then
# clusters, fits and drives the goals from it for every K. The DAG runs 10 seeds:
#   python -m pipeline +experiment=segway_goal_data   (more: 'seed=range(0,20)')
defaults:
  - override /stage: all
  - override /system: segway_sim
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

stage:
  chain: [collect]

paths:
  data: data/segway_curve/collect/seed_${seed}

workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/segway_curve/collect/.hydra
  sweeper:
    params:
      seed: range(0,10)
