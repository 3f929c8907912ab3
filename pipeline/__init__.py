"""diffgp: learn dynamics with GPs, differentiate the posterior, control with LTV-MPC.

The maths lives in importable modules that know nothing of files, Hydra or DVC:
``pipeline.systems`` (analytic models), ``pipeline.plants`` (PyBullet simulators),
``pipeline.gp`` (fit and closed-form posterior), ``pipeline.affine`` (discrete and
continuous affine models), ``pipeline.mpc`` (LTV-MPC, Algorithm 1).  File IO lives in
``pipeline.artifacts``; the stages in ``stages/`` glue the two together.
"""

__version__ = "0.1.0"
