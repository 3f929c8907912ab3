"""Multirun jobs write apart: a shared plain ``paths.data`` becomes one folder per job."""

from __future__ import annotations

from conftest import run_cli

from pipeline import artifacts
from pipeline.multirun import job_folder, swept_keys


def test_job_folder_names_the_job_by_the_keys_the_sweep_varies():
    swept = swept_keys(["stage=all", "seed=0,1", "paths.data=runs/s", "+model.restarts=range(1,3)"],
                       {"mpc.horizon": "10,20"})
    assert swept == {"seed", "model.restarts", "mpc.horizon"}
    assert job_folder(["stage=all", "seed=1", "paths.data=runs/s", "+model.restarts=2", "mpc.horizon=20"],
                      swept) == "model.restarts=2,mpc.horizon=20,seed=1"
    assert job_folder(["stage=collect"], swept) == ""


def test_a_seed_sweep_into_one_folder_keeps_each_jobs_data(tmp_path):
    """`-m stage=collect seed=0,1 paths.data=<root>`: each seed's transitions under <root>/seed=<k>,
    and they differ (seed 0 does not read or overwrite seed 1's)."""
    root = tmp_path / "runs"
    proc = run_cli("-m", "stage=collect", "system=pendulum", "seed=0,1", f"paths.data={root}",
                   "system.datasets.phase.n=5", "system.datasets.swingup.n=5",
                   f"hydra.sweep.dir={tmp_path / 'multirun'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    frames = {}
    for seed in (0, 1):
        path = root / f"seed={seed}" / "pendulum" / "collect" / "swingup.parquet"  # only the swept key
        frames[seed] = artifacts.to_numpy(artifacts.read_artifact(path, artifacts.TRANSITIONS).frame, "x")
    assert not (root / "pendulum").exists()
    assert frames[0].shape == frames[1].shape and not (frames[0] == frames[1]).all()
