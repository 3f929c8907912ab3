"""diffgp: learn dynamics with GPs, differentiate the posterior, control with LTV-MPC.

The maths lives in importable modules that know nothing of files, Hydra or DVC:
``pipeline.systems`` (analytic models), ``pipeline.plants`` (PyBullet simulators),
``pipeline.gp`` (fit and closed-form posterior), ``pipeline.affine`` (discrete and
continuous affine models), ``pipeline.mpc`` (LTV-MPC, Algorithm 1).  File IO lives in
``pipeline.artifacts``; the stages in ``stages/`` glue the two together. ``pipeline.api`` is
the Python API for notebooks and robot loops (``fit``, ``load_model``, ``LearnedModel``,
``Controller``; re-exported here, imported on first use).
"""

__version__ = "0.1.0"

_API = ("fit", "load_model", "LearnedModel", "Controller")


def __getattr__(name: str):
    """``pipeline.fit`` & co. from :mod:`pipeline.api`, imported only when asked for (the CLI
    and the stages do not pay for it, and ``pipeline.api``'s imports cannot cycle back here)."""
    if name in _API:
        from pipeline import api

        return getattr(api, name)
    raise AttributeError(f"module 'pipeline' has no attribute '{name}'")
