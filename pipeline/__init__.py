"""diffgp: learn dynamics with GPs, differentiate the posterior, control with LTV-MPC.

The maths lives in importable modules that know nothing of files, Hydra or DVC:
``pipeline.systems`` (analytic models), ``pipeline.plants`` (PyBullet simulators),
``pipeline.gp`` (fit and closed-form posterior), ``pipeline.affine`` (discrete and
continuous affine models), ``pipeline.mpc`` (LTV-MPC, Algorithm 1).  File IO lives in
``pipeline.artifacts``; the stages in ``stages/`` glue the two together. ``pipeline.api`` is
the Python API for notebooks and robot loops (``fit``, ``load_model``, ``LearnedModel``,
``Controller``; re-exported here, imported on first use).
"""

import os as _os

__version__ = "0.1.0"

# The same floating-point code paths on every x86-64 CPU with AVX2, Intel or AMD, with or without
# AVX-512, whatever its core count: the BLAS and vector kernels each library picks by CPU round
# differently in the last digit, and a closed loop near a margin (a push the controller barely
# survives) can turn on that digit. Read when the libraries load, so set here, before
# `python -m pipeline` imports any of them; a value the user already set wins. (numpy's OpenBLAS
# and scipy's, torch's MKL and its own kernels, numpy's dispatched loops.) One OpenBLAS thread also
# makes the small factorisations of the controller step fast: with OpenBLAS's default of one
# thread per core, a pushed segway run spent 15 ms per condensing step at N = 40 while both cores
# were busy, 1.1 ms on one thread (torch's threads are set by model.threads).
CPU_NEUTRAL_NUMERICS = {
    "OPENBLAS_NUM_THREADS": "1",
    "OPENBLAS_CORETYPE": "Haswell",
    "MKL_CBWR": "AVX2,STRICT",
    "ATEN_CPU_CAPABILITY": "avx2",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}
for _key, _value in CPU_NEUTRAL_NUMERICS.items():
    _os.environ.setdefault(_key, _value)

_API = ("fit", "load_model", "LearnedModel", "Controller")


def __getattr__(name: str):
    """``pipeline.fit`` & co. from :mod:`pipeline.api`, imported only when asked for (the CLI
    and the stages do not pay for it, and ``pipeline.api``'s imports cannot cycle back here)."""
    if name in _API:
        from pipeline import api

        return getattr(api, name)
    raise AttributeError(f"module 'pipeline' has no attribute '{name}'")
