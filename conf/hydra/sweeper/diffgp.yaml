# Hydra's basic sweeper, validating a batch once per kind of job (hydra_plugins/diffgp_sweeper/):
# a sweep over values no longer composes every job's config twice.
_target_: hydra_plugins.diffgp_sweeper.DiffgpSweeper
max_batch_size: null
params: null
