# The segway simulation with five times the data, through a sparse GP (pipeline/gp/sparse.py):
# 5000 transitions (~250 s) of the nominal MPC driving the goal sequence. The paper's recipe keeps
# K = 180 of them by clustering and fits an exact GP (closed-loop model gp); gp_sparse conditions
# on all 5000, with those 180 rows as inducing points, so its controller step costs the same.
defaults:
  - segway_sim
  - _self_

name: segway_sparse
datasets:
  goals:
    n: 5000
    n_clusters: 180
    sparse_gp: true
closed_loop:
  models: [gp_sparse, gp, gp_affine, gp_select, affine, nominal]
