# @package _global_
# The segway goal curve (segway_goal_curve.yaml) on the designed excitation's data
# (+experiment=segway_excitation_data), into data/segway_excitation/k_<K>/seed_<seed>/;
# reports/ablations sets it beside the white-noise curve. The DAG runs K in {8, 12} x 10 seeds,
# where the white-noise curve turns (CI's budget); the white curve's grid is one command:
#   python -m pipeline +experiment=segway_excitation_curve 'system.datasets.goals.n_clusters=6,8,12,20'
defaults:
  - segway_goal_curve

paths:
  data: data/segway_excitation/k_${system.datasets.goals.n_clusters}/seed_${seed}
  collect_from: data/segway_excitation/collect/seed_${seed}

system:   # (the exploration is the data's, segway_excitation_data.yaml; its meta names it in the report)
  closed_loop:
    models: [gp, gp_affine, gp_select, affine]

hydra:
  sweep:
    dir: data/segway_excitation/.hydra
  sweeper:
    params:
      system.datasets.goals.n_clusters: 8,12
