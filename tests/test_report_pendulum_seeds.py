"""The pendulum report's seed sweep (stages/report_pendulum.py::_seed_sweep): rates over the seeds'
rollouts, and a sweep cut short refused with the seeds it lacks (not a KeyError, not a rate over fewer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from test_ablations import _rollout

from pipeline.artifacts import AFFINE_GRID, array_column, write_artifact
from pipeline.catalog import Catalog
from pipeline.errors import ArtifactError


def _phase_grid(path: Path, rel_rms_error: float) -> None:
    n = 2
    frame = pl.DataFrame({**{c: array_column(np.zeros((n, 2))) for c in ("x", "C", "C_c", "xdot_est", "xdot_true")},
                          "u": array_column(np.zeros((n, 1))),
                          **{c: array_column(np.zeros((n, 2, 2))) for c in ("A", "A_c")},
                          **{c: array_column(np.zeros((n, 2, 1))) for c in ("B", "B_c")},
                          "error": pl.Series(np.zeros(n), dtype=pl.Float64)})
    write_artifact(path, frame, AFFINE_GRID, config={}, meta={"rel_rms_error": rel_rms_error})


def _seeds(root: Path, outcomes: dict) -> Path:
    """seed_<s>/ folders: a phase grid each and the given models' swing-up rollouts (time or None)."""
    for seed, models in outcomes.items():
        job = Catalog(root / f"seed_{seed}", root, "pendulum")
        _phase_grid(job.derived("phase"), 1e-4 * (seed + 1))
        for model, time in models.items():
            _rollout(time is not None, time).write(job.rollout(model), config={},
                                                   meta={"success": time is not None, "time_to_target_s": time})
    return root


def test_rates_over_every_seed_and_a_model_not_run_is_left_out(tmp_path):
    from conftest import compose_config

    from stages.report_pendulum import _seed_sweep

    root = _seeds(tmp_path / "seeds", {0: {"gp": 2.0, "affine": None}, 1: {"gp": None, "affine": None},
                                       2: {"gp": 3.0, "affine": None}})
    with compose_config(["system=pendulum", "stage=report"]) as cfg:
        out = _seed_sweep(cfg, root)
    assert out["n_seeds"] == 3 and out["phase_rel_rms_error"]["max"] == pytest.approx(3e-4)
    assert out["swingup_gp"] == {"success_rate": pytest.approx(2 / 3), "median_time_s": 2.5}
    assert out["swingup_affine"] == {"success_rate": 0.0, "median_time_s": None}
    assert "swingup_gp_affine" not in out


def test_a_sweep_cut_short_names_the_seeds_it_lacks(tmp_path):
    from conftest import compose_config

    from stages.report_pendulum import _seed_sweep

    root = _seeds(tmp_path / "seeds", {0: {"gp": 2.0, "affine": None}, 1: {"affine": None},
                                       2: {"gp": 3.0, "affine": None}})
    with compose_config(["system=pendulum", "stage=report"]) as cfg:
        with pytest.raises(ArtifactError, match=r"model gp has no swing-up rollout for seed\(s\) \[1\] \(of 3\)"):
            _seed_sweep(cfg, root)
