"""Sweeps on an existing engine: the shipped launcher configs (conf/hydra/launcher/), a real local
Ray instance giving the local launcher's results, and a resumed sweep running only what did not
finish.

Every sweep here is the pendulum data curve's (``+experiment=pendulum_data_curve``) cut to two
jobs of a few seconds each: collect, cluster, fit, closed loop per job, each in its own folder.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from conftest import run_cli

from pipeline import CPU_NEUTRAL_NUMERICS, artifacts

SMALL = ["seed=0,1", "system.datasets.swingup.n=12", "~system.datasets.phase", "system.closed_loop.duration_s=1.5",
         "model.restarts=1"]


def _sweep(root: Path, launcher: str, *extra: str, chain: str | None = None):
    args = ["+experiment=pendulum_data_curve", f"paths.data={root}/n_${{system.datasets.swingup.n}}/seed_${{seed}}",
            f"hydra.sweep.dir={root}/.hydra", f"hydra/launcher={launcher}", *SMALL, *extra]
    if chain:
        args.append(f"stage.chain={chain}")
    return run_cli(*args, timeout=600)


def _contents(root: Path) -> dict[str, tuple]:
    """Every artifact under ``root`` (step timings aside: wall clock) as (table, meta): its data
    and what its stage recorded, without the provenance's input paths (they name ``root``)."""
    out = {}
    for path in sorted(root.rglob("*.parquet")):
        if "timing" in path.parent.name:
            continue
        provenance = json.loads(pq.read_schema(path).metadata[artifacts.METADATA_KEY])
        provenance.pop("inputs")
        out[str(path.relative_to(root))] = (pq.read_table(path), provenance)
    return out


def _cfg_hydra(launcher: str) -> dict:
    proc = run_cli("+experiment=pendulum_data_curve", f"hydra/launcher={launcher}", "--cfg", "hydra", "--resolve")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return yaml.safe_load(proc.stdout)["hydra"]["launcher"]


def test_the_shipped_launchers_compose_with_one_override():
    local, ray, slurm = (_cfg_hydra(name) for name in ("local", "ray_cluster", "slurm"))
    assert local["_target_"].endswith("JoblibLauncher") and local["n_jobs"] == 2
    assert ray["_target_"].endswith("RayLauncher") and ray["ray"]["remote"]["num_cpus"] == 1
    assert ray["ray"]["init"]["runtime_env"]["env_vars"] == CPU_NEUTRAL_NUMERICS  # remote workers' numerics
    assert slurm["_target_"].endswith("SlurmLauncher")
    assert (slurm["cpus_per_task"], slurm["tasks_per_node"], slurm["nodes"]) == (1, 1, 1)


@pytest.mark.slow
def test_a_sweep_on_a_local_ray_instance_equals_the_local_launchers(tmp_path):
    """The same two jobs through joblib and through Ray (an instance the launcher starts on this
    machine): every artifact's data and recorded meta identical."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="the cluster extra is not installed")
    local, ray = tmp_path / "local", tmp_path / "ray"
    for root, launcher in ((local, "local"), (ray, "ray_cluster")):
        proc = _sweep(root, launcher)
        assert proc.returncode == 0, f"{launcher}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    a, b = _contents(local), _contents(ray)
    assert len(a) == 2 * 14 - 2 * 4 and set(a) == set(b)  # per job 14 artifacts, less 4 timing files
    for name in a:
        assert a[name][0].equals(b[name][0]), f"{name}: data differ between the local and the Ray launcher"
        assert a[name][1] == b[name][1], f"{name}: recorded meta differ between the local and the Ray launcher"


def test_a_resumed_sweep_runs_only_the_jobs_that_did_not_finish(tmp_path):
    """Run two jobs, lose one (as an interrupted sweep would), rerun with resume=true: the finished
    job is skipped (its files untouched), the lost one is recomputed identically; a changed
    config reruns even a finished job."""
    chain = "[collect,cluster]"
    root = tmp_path / "sweep"
    assert _sweep(root, "local", chain=chain).returncode == 0
    first = _contents(root)
    kept, lost = root / "n_12" / "seed_0", root / "n_12" / "seed_1"
    stamps = {p: p.stat().st_mtime_ns for p in kept.rglob("*") if p.is_file()}
    assert (kept / "pendulum" / "chain_finished.json").exists()
    shutil.rmtree(lost)
    proc = _sweep(root, "local", "resume=true", chain=chain)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.count("all: skipped: this job finished before with the same config") == 1
    assert {p: p.stat().st_mtime_ns for p in kept.rglob("*") if p.is_file()} == stamps
    again = _contents(root)
    assert set(again) == set(first)
    for name in first:
        assert first[name][0].equals(again[name][0]) and first[name][1] == again[name][1], name
    changed = _sweep(root, "local", "resume=true", "system.datasets.swingup.state_high=[3.0,6.0]", chain=chain)
    assert changed.returncode == 0, changed.stderr[-3000:]
    assert "skipped" not in changed.stdout
    assert any(p.stat().st_mtime_ns != t for p, t in stamps.items() if p.exists())
