# @package _global_
# The pendulum data curve (pendulum_data_curve.yaml: the same chain, grid and seeds) with the
# training points placed by a space-filling design instead of independent uniform draws, into
# data/pendulum_designs/<design>/n_<n>/seed_<seed>/ (reports/ablations/ compares the designs).
# The DAG runs the Sobol' design on n in {6, 8, 12} x 20 seeds, where the uniform curve climbs from
# 0 to 10/10 (CI's budget); both designs on the data curve's grid are one command:
#   python -m pipeline +experiment=pendulum_design_curve '~system.datasets.phase' \
#     'system.datasets.swingup.design=sobol,lhs' 'system.datasets.swingup.n=6,8,12,20,34'
defaults:
  - pendulum_data_curve

paths:
  data: data/pendulum_designs/${system.datasets.swingup.design}/n_${system.datasets.swingup.n}/seed_${seed}

system:
  datasets:
    swingup:
      design: sobol

hydra:
  sweep:
    dir: data/pendulum_designs/.hydra
  sweeper:
    params:
      system.datasets.swingup.n: 6,8,12
