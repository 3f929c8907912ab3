# Sweeps on a SLURM cluster (hydra-submitit-launcher; `pip install -e '.[cluster]'`):
# `hydra/launcher=slurm`, e.g. `hydra.launcher.partition=cpu`. One job per sweep point, one CPU
# each, as a job array; submitit's logs go to <sweep dir>/.submitit/. The nodes must share the
# checkout (its .venv) and paths.data. Per-job numerics are pinned by `import pipeline` in each job.
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 64
partition: ${oc.env:SLURM_PARTITION,null}
