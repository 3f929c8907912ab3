# Sweeps on this machine (the default of conf/experiment/): joblib's worker processes, two jobs at
# once. Every job is its own process (own simulator client, RNGs, output folder).
defaults:
  - joblib

n_jobs: 2
