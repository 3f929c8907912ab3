# @package _global_
# The pendulum data curve (pendulum_data_curve.yaml: the same chain, grid and seeds) with the
# training points placed by another design than independent uniform draws, into
# data/pendulum_designs/<design>/n_<n>/seed_<seed>/ (reports/ablations/ compares the designs).
# The DAG runs the Sobol' design (space-filling) and the variance design (sequential: each next
# sample where the GP knows least along its MPC's plans) on n in {6, 8, 12} x 20 seeds, where the
# uniform curve climbs from 0 to 10/10 (CI's budget); every design on the data curve's grid is one command:
#   python -m pipeline +experiment=pendulum_design_curve '~system.datasets.phase' \
#     'system.datasets.swingup.design=sobol,lhs,variance' 'system.datasets.swingup.n=6,8,12,20,34'
defaults:
  - pendulum_data_curve

paths:
  data: data/pendulum_designs/${system.datasets.swingup.design}/n_${system.datasets.swingup.n}/seed_${seed}

hydra:
  sweep:
    dir: data/pendulum_designs/.hydra
  sweeper:
    params:
      system.datasets.swingup.design: sobol,variance
      system.datasets.swingup.n: 6,8,12
