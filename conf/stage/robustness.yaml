name: robustness
description: pushes under an unmodelled swinging weight, GP-MPC against the nominal MPC
