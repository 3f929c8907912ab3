# @package _global_
# How few training points the segway GP-MPC needs: cluster the main run's 1000 transitions
# into K points, fit, and drive the goals, for each K; each K into data/segway_points/k_<K>/.
#   python -m pipeline +experiment=segway_points
defaults:
  - override /stage: all
  - override /system: segway_sim
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

stage:
  chain: [cluster, fit, evaluate]

paths:
  data: data/segway_points/k_${system.datasets.goals.n_clusters}
  collect_from: data          # the main run's collected transitions, shared by every K

system:
  closed_loop:
    models: [gp, gp_affine, gp_select, affine, gp_tight]

# Jobs run side by side (the local launcher: two at once): each job's fits and closed loops then stay in one process.
workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/segway_points/.hydra
  sweeper:
    params:
      system.datasets.goals.n_clusters: 130,100,80,60,40,25,20,15,12,10,8
