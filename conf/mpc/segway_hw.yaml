# The segway baseline MPC, as for segway_sim: used on the twin for logging and as the GP-MPC.
defaults:
  - segway_sim
  - _self_
