"""Writes stay where the user said: twin logs under paths.data and never over a user's files,
no stale temporaries after a killed stage, the usual permissions, no fit worker outliving its stage."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, assert_one_error_line, run_main, tree

from pipeline import artifacts
from pipeline.logs.writers import may_overwrite, write_csv, write_mcap_json, write_rosbag2

COMMITTED_LOGS = ROOT / "data" / "segway_hw" / "logs"
META = {"source": "tests/test_writes.py"}


def _twin_logs(root: Path, *extra: str):
    return run_main("stage=twin_logs", "system=segway_hw", f"paths.data={root}", *extra)


def _tiny_log(path: Path, metadata=META) -> Path:
    """A 3-sample log in the format of ``path`` (.csv, .mcap, else a bag)."""
    t, x, u = np.arange(3) * 0.05, np.zeros((3, 7)), np.zeros((3, 2))
    if path.suffix == ".csv":
        write_csv(path, t, {"X": x[:, 0]}, metadata)
    else:
        (write_mcap_json if path.suffix == ".mcap" else write_rosbag2)(path, t, x, t, u, metadata)
    return path


# --- twin_logs --------------------------------------------------------------------------------
@pytest.mark.parametrize("target", ["twin_bag", "twin.csv"])
def test_twin_logs_refuses_a_users_files_and_deletes_nothing(tmp_path, target):
    logs = tmp_path / "segway_hw" / "logs"
    if target == "twin_bag":
        (logs / "twin_bag").mkdir(parents=True)
        (logs / "twin_bag" / "my_notes.txt").write_text("the robot's first run\n")
    else:
        logs.mkdir(parents=True)
        (logs / "twin.csv").write_text("t,X\n0.0,1.0\n")  # a user's CSV: no sidecar of ours
    before = tree(tmp_path)
    result = _twin_logs(tmp_path)
    assert result.code == 2
    line = assert_one_error_line(result.stderr, f"error: {logs / target}: exists and is not a log twin_logs wrote")
    assert "nothing was written" in line
    assert tree(tmp_path) == before


def test_twin_logs_writes_under_paths_data_and_may_rewrite_its_own_logs(tmp_path):
    committed = tree(COMMITTED_LOGS)
    for run in range(2):
        result = _twin_logs(tmp_path, "system.twin.log_duration_s=0.5")
        assert result.code == 0, result.stderr
    logs = tmp_path / "segway_hw" / "logs"
    assert sorted(p.name for p in logs.iterdir()) == ["twin.csv", "twin.meta.json", "twin_bag"]
    assert sorted(p.name for p in (logs / "twin_bag").iterdir()) == ["diffgp.json", "metadata.yaml", "twin_bag.db3"]
    assert tree(COMMITTED_LOGS) == committed


def test_may_overwrite_only_what_the_writers_wrote(tmp_path):
    assert may_overwrite(tmp_path / "new_bag") and may_overwrite(tmp_path / "new.csv")
    (tmp_path / "empty_bag").mkdir()
    assert may_overwrite(tmp_path / "empty_bag")
    for name in ("bag", "log.csv", "log.mcap"):
        assert may_overwrite(_tiny_log(tmp_path / "ours" / name)), name
        assert not may_overwrite(_tiny_log(tmp_path / "theirs" / name, metadata=None)), name
    (tmp_path / "ours" / "bag" / "extra.txt").write_text("a user's file in our bag\n")
    assert not may_overwrite(tmp_path / "ours" / "bag")
    (tmp_path / "file_bag").write_text("not a folder\n")
    assert not may_overwrite(tmp_path / "file_bag")


def test_a_bag_never_replaces_a_users_folder(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "data.bin").write_bytes(b"\x00\x01")
    with pytest.raises(FileExistsError):
        _tiny_log(bag)
    assert tree(tmp_path) == {"bag": None, "bag/data.bin": tree(bag / "data.bin")["data.bin"]}


# --- temporaries and permissions ----------------------------------------------------------------
def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    target = tmp_path / "out" / "t.parquet"
    code = ("import sys, time; from pathlib import Path; from pipeline.artifacts import write_atomic\n"
            "def slow(tmp):\n    tmp.write_bytes(b'half'); print('writing', flush=True); time.sleep(60)\n"
            "write_atomic(Path(sys.argv[1]), slow)\n")
    child = subprocess.Popen([sys.executable, "-c", code, str(target)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "writing"
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    (stale,) = target.parent.iterdir()
    assert stale.name.startswith(".t.parquet.") and stale.name.endswith(".tmp")
    live = target.parent / f".other.parquet.{os.getpid()}-0123abcd.tmp"  # a writer still running: kept
    live.write_bytes(b"")
    frame = artifacts.transitions_frame(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros((2, 2)), np.arange(2))
    artifacts.write_artifact(target, frame, artifacts.TRANSITIONS, config={})
    assert sorted(p.name for p in target.parent.iterdir()) == sorted([live.name, "t.parquet"])


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_files_get_the_usual_permissions(tmp_path, umask):
    old = os.umask(umask)
    try:
        artifacts.write_json_atomic(tmp_path / "a.json", {"a": 1})
        bag = _tiny_log(tmp_path / "bag")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o666 & ~umask
    assert bag.stat().st_mode & 0o777 == 0o777 & ~umask


# --- fit workers --------------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_fit_workers_die_with_a_killed_parent():
    """A fit of several seconds per restart in 2 forked workers; SIGKILL the parent mid-fit."""
    code = ("import numpy as np; from pipeline.gp.fit import FitSettings, fit_gps\n"
            "rng = np.random.default_rng(0); s = rng.uniform(-1, 1, (800, 4))\n"
            "y = np.sin(3 * s) @ rng.normal(size=(4, 2)) + 0.01 * rng.normal(size=(800, 2))\n"
            "fit_gps(s, y, [], [0, 1, 2, 3], FitSettings(restarts=2, max_iter=5000, noise_floor=1e-8, "
            "noise_init=1e-4, period=6.283, seed=0, workers=2))\n")
    parent, workers = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT), []
    try:
        deadline = time.monotonic() + 60
        while len(workers := _children(parent.pid)) < 2:
            assert parent.poll() is None and time.monotonic() < deadline, "the fit never started its workers"
            time.sleep(0.05)
        time.sleep(0.5)  # the workers are computing
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 3
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(map(_alive, workers)), f"workers {workers} outlived their parent"
    finally:  # whatever happened, end the processes this test started
        parent.kill()
        for pid in filter(_alive, workers):
            os.kill(pid, signal.SIGKILL)


# --- a stage writes all of its outputs or none ------------------------------------------------
def test_all_or_nothing_moves_every_staged_file_into_place_only_when_the_block_succeeds(tmp_path):
    old = tmp_path / "kept" / "a.json"
    artifacts.write_json_atomic(old, {"v": 0})
    before = tree(tmp_path)
    with pytest.raises(RuntimeError, match="second dataset"):
        with artifacts.all_or_nothing():
            artifacts.write_json_atomic(old, {"v": 1})
            artifacts.write_bytes_atomic(tmp_path / "new" / "deep" / "b.bin", b"x")
            assert not (tmp_path / "new").exists() and json.loads(old.read_text()) == {"v": 0}  # staged, not placed
            raise RuntimeError("the second dataset is malformed")
    assert tree(tmp_path) == before  # no file, no folder, the old output as it was
    with artifacts.all_or_nothing():
        artifacts.write_json_atomic(old, {"v": 1})
        with artifacts.all_or_nothing():  # an inner block joins the outer one
            artifacts.write_bytes_atomic(tmp_path / "new" / "deep" / "b.bin", b"x")
        artifacts.write_json_atomic(old, {"v": 2})  # a later write of the same path wins
        assert not (tmp_path / "new").exists()
    assert json.loads(old.read_text()) == {"v": 2} and (tmp_path / "new" / "deep" / "b.bin").read_bytes() == b"x"
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["a.json"]  # no temporaries left


def test_a_stage_failing_on_its_second_dataset_leaves_no_output_of_the_first(tmp_path):
    """Through the entry point: cluster reads 'phase' (fine) then 'swingup' (missing)."""
    data = tmp_path / "data"
    assert run_main("stage=collect", "system=pendulum", f"paths.data={data}").code == 0
    (data / "pendulum" / "collect" / "swingup.parquet").unlink()
    before = tree(tmp_path)
    result = run_main("stage=cluster", "system=pendulum", f"paths.data={data}")
    assert result.code == 2 and "swingup.parquet" in assert_one_error_line(result.stderr)
    assert tree(tmp_path) == before and not (data / "pendulum" / "cluster").exists()
