# Sweeps on this machine (the default of conf/experiment/): joblib's worker processes, two jobs at
# once. Each job gets its own simulator client, RNGs and output folder (a worker process may run
# several jobs in turn: nothing the pipeline computes is cached across them).
defaults:
  - joblib

n_jobs: 2
