"""`import pipeline` pins the numerical kernels before numpy, scipy or torch load
(pipeline.CPU_NEUTRAL_NUMERICS): one code path on every x86-64 CPU with AVX2, one OpenBLAS
thread. Checked in a fresh interpreter, as `python -m pipeline` starts, by asking the libraries
which kernels they took."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

import pipeline
from conftest import ROOT

PROBE = """
import json, pipeline, numpy, scipy.linalg, torch
from threadpoolctl import threadpool_info
from numpy._core._multiarray_umath import __cpu_features__ as features
print(json.dumps({"openblas": [(i.get("architecture"), i["num_threads"]) for i in threadpool_info()
                               if i["internal_api"] == "openblas"],
                  "torch": torch.backends.cpu.get_cpu_capability(),
                  "numpy_v4": bool(features.get("X86_V4")), "numpy_v3": bool(features.get("X86_V3"))}))
"""

pytestmark = pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="the pins are for x86-64")


def _probe(**env) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in pipeline.CPU_NEUTRAL_NUMERICS}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env={**clean, **env}, capture_output=True, text=True,
                         check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_pipeline_pins_one_kernel_path_before_the_libraries_load():
    found = _probe()
    if not found["numpy_v3"]:
        pytest.skip("this CPU has no AVX2: the pinned path does not exist here")
    assert found["openblas"] and all(arch == "Haswell" and threads == 1 for arch, threads in found["openblas"]), found
    assert found["torch"] == "AVX2"
    assert found["numpy_v4"] is False  # numpy's AVX-512 loops switched off


def test_a_value_the_user_set_wins():
    found = _probe(OPENBLAS_NUM_THREADS="2")
    assert all(threads == min(2, os.cpu_count() or 1) for _, threads in found["openblas"]), found
