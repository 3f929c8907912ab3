# @package _global_
# The segway goal curve (segway_goal_curve.yaml) on the same data, its per-seed collections
# (data/segway_curve/collect/seed_<seed>/), with the K training rows chosen by a pilot GP's posterior
# variance instead of by clustering (cluster: variance, pipeline/variance_selection.py: greedy, the
# pilot fitted on the 40 rows the clustering keeps at 40), into data/segway_selection/k_<K>/seed_<seed>/;
# reports/ablations sets it beside the clustered curve. The DAG runs K in {8, 12} x 10 seeds, where the
# clustered curve turns (CI's budget); the clustered curve's grid is one command:
#   python -m pipeline +experiment=segway_selection_curve 'system.datasets.goals.n_clusters=6,8,12,20'
defaults:
  - segway_goal_curve

paths:
  data: data/segway_selection/k_${system.datasets.goals.n_clusters}/seed_${seed}

system:
  datasets:
    goals:
      cluster: variance
  closed_loop:
    models: [gp, gp_affine, gp_select, affine]

hydra:
  sweep:
    dir: data/segway_selection/.hydra
  sweeper:
    params:
      system.datasets.goals.n_clusters: 8,12
