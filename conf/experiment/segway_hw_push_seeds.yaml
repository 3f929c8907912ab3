# @package _global_
# The push margin over seeds (reports/ablations/): for each seed, the robustness model refitted
# (its restarts seeded) on the same clustered logs and every controller pushed at each impulse
# through a new sensor-noise sequence, into data/segway_hw_pushes/seed_<seed>/.
#   python -m pipeline +experiment=segway_hw_push_seeds '~system.datasets.move_forward'
# then `python -m pipeline stage=ablations`. '~system.datasets.move_forward' leaves out the
# move-forward dataset, which the pushes do not use (it halves the fit time). The DAG runs 10
# seeds and the impulses below (CI's budget); more: 'seed=range(0,20)'.
defaults:
  - override /stage: all
  - override /system: segway_hw
  - override /hydra/launcher: local   # conf/hydra/launcher/: local | ray_cluster | slurm

stage:
  chain: [cluster, fit, robustness]

paths:
  data: data/segway_hw_pushes/seed_${seed}
  collect_from: data          # the main run's ingested logs, shared by every seed

system:
  closed_loop:
    dataset: robustness       # (the move-forward task is not run here)
  offline: null
  robustness:
    impulse_sweep: [30.0, 40.0, 50.0, 60.0]

# Jobs run side by side (the local launcher: two at once): each job's fits and closed loops then stay in one process.
workers: 1
model:
  workers: 1

hydra:
  mode: MULTIRUN
  sweep:
    dir: data/segway_hw_pushes/.hydra
  sweeper:
    params:
      seed: range(0,10)
