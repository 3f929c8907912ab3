# @package _global_
# The segway goal task against the number of training points K, over seeds (reports/ablations/):
# for every (K, seed), that seed's data (+experiment=segway_goal_data), clustered to K points, the
# fits (restarts seeded by the seed) and the five goals, into data/segway_curve/k_<K>/seed_<seed>/.
# New data, clustering and fit per seed. The DAG runs this reduced grid (4 K x 10 seeds, CI's
# budget; seed 0 is also the segway report's K sweep); a fuller grid is one command after the data of as many seeds:
#   python -m pipeline +experiment=segway_goal_data 'seed=range(0,20)'
#   python -m pipeline +experiment=segway_goal_curve 'seed=range(0,20)' \
#     'system.datasets.goals.n_clusters=6,8,10,12,16,20,40,80,180'
# then `python -m pipeline stage=ablations`.
defaults:
  - override /stage: all
  - override /system: segway_sim
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

stage:
  chain: [cluster, fit, evaluate]

paths:
  data: data/segway_curve/k_${system.datasets.goals.n_clusters}/seed_${seed}
  collect_from: data/segway_curve/collect/seed_${seed}   # this seed's collection, shared by every K

system:
  closed_loop:
    models: [gp, gp_affine, gp_select, affine, gp_tight]   # the nominal model does not depend on the data

workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/segway_curve/.hydra
  sweeper:
    params:
      system.datasets.goals.n_clusters: 6,8,12,20
      seed: range(0,10)
