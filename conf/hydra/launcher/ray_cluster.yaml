# Sweeps on Ray (hydra-ray-launcher; `pip install -e '.[cluster]'`): `hydra/launcher=ray_cluster`.
# Every job is a Ray task on one CPU. With RAY_ADDRESS unset, Ray starts a local instance for the
# sweep (this machine's cores); set RAY_ADDRESS=auto (or ray://<head>:10001) to use a running
# cluster. Workers get the pipeline's CPU-neutral numerics pins (pipeline.CPU_NEUTRAL_NUMERICS), so
# a job's results equal the local launcher's. The machines must share the checkout and paths.data.
defaults:
  - ray

ray:
  init:
    address: ${oc.env:RAY_ADDRESS,null}
    include_dashboard: false
    runtime_env:
      env_vars: ${diffgp_numerics:}
  remote:
    num_cpus: 1
