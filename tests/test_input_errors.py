"""Every input error is one line ``error: <where>: <problem>``, exit status 2, nothing written.

1. Config errors through the entry point (in process; a few through the real CLI): Hydra's
   composition errors, choices, missing values, ranges; --help, --cfg job and -m still work.
2. An artifact of another system's layout where a stage reads.
3. Clustering an input too large for Ward linkage: reduced, memory-bounded.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import CONF_DIR, assert_one_error_line, run_cli, run_main, tree

from pipeline import artifacts
from pipeline.clustering import reduce_transitions

TINY = ["system.datasets.phase.n=4", "system.datasets.swingup.n=4"]


def _args(root: Path | str, *extra: str) -> list[str]:
    """stage=collect (it writes as soon as it runs) into ``root``, tiny, with ``extra``."""
    return ["stage=collect", "system=pendulum", f"paths.data={root}/data", f"paths.reports={root}/reports", *TINY, *extra]


@pytest.fixture(scope="module")
def conf_before():
    return tree(CONF_DIR)


# (overrides, the start of the error line)
CONFIG_ERRORS = [
    (["system=nosuch"], "error: system=nosuch: no option 'nosuch' in config group 'system' (available: "),
    (["stage=nope"], "error: stage=nope: no option 'nope'"),
    (["mpc.horizn=5"], "error: mpc.horizn: "),
    (["+model.restart=3"], "error: model.restart: "),
    (["model.restarts=many"], "error: model.restarts: "),
    (["mpc.candidate=rolout"], "error: mpc.candidate: Invalid value 'rolout', expected one of [rollout, shifted]"),
    (["mpc.qp_form=condensd"], "error: mpc.qp_form: Invalid value 'condensd'"),
    (["system.plant=analytc"], "error: system.plant: "),
    (["mpc.u_lo=[0.5"], "error: mpc.u_lo=[0.5: no viable alternative"),
    (["system.physics_dt=???"], "error: system.physics_dt: Missing mandatory value"),
    (["paths.data=${nosuch}"], "error: paths.data: Interpolation key 'nosuch' not found"),
    (["system.datasets.swingup.period=0"], "error: system.datasets.swingup.period: 0.0 must be > 0"),
    (["system.datasets.phase.period=-0.01"], "error: system.datasets.phase.period: -0.01 must be > 0"),
    (["mpc.u_lo=[0.5]", "mpc.u_hi=[-0.5]"], "error: mpc.u_lo[0]: 0.5 exceeds mpc.u_hi[0] = -0.5"),
    (["mpc.horizon=0"], "error: mpc.horizon: "),
    (["system.name=../../x"], "error: system.name: '../../x' is not a name"),
    (["system.closed_loop.models=[gp,tru]"], "error: system.closed_loop.models: "),
]


@pytest.mark.parametrize(("overrides", "start"), CONFIG_ERRORS, ids=lambda v: ",".join(v) if isinstance(v, list) else "")
def test_a_config_error_is_one_line_and_exit_2(tmp_path, conf_before, overrides, start):
    result = run_main(*_args(tmp_path, *overrides))
    assert result.code == 2, result
    assert_one_error_line(result.stderr, start)
    assert not list(tmp_path.rglob("*")), "written: " + ", ".join(map(str, tmp_path.rglob("*")))
    assert tree(CONF_DIR) == conf_before


def test_system_name_outside_the_data_folder_writes_nothing_anywhere(tmp_path):
    """The name would put the artifacts two folders above paths.data."""
    root = tmp_path / "a" / "b"
    result = run_main(*_args(root, "system.name=../../escaped"))
    assert result.code == 2
    assert_one_error_line(result.stderr, "error: system.name: ")
    assert not list(tmp_path.rglob("*"))


def test_the_control_run_writes(tmp_path):
    """The same arguments without an error collect (so the tests above can fail)."""
    result = run_main(*_args(tmp_path))
    assert result.code == 0 and result.stderr == "", result
    assert (tmp_path / "data" / "pendulum" / "collect" / "swingup.parquet").is_file()


def test_through_the_real_cli(tmp_path):
    """The subprocess: composition (Hydra), a choice, a checked value, a missing one; --cfg job; --help."""
    chosen = (["system=nosuch"], ["mpc.candidate=rolout"], ["mpc.u_lo=[0.5]", "mpc.u_hi=[-0.5]"], ["system.physics_dt=???"])
    for overrides, start in (case for case in CONFIG_ERRORS if case[0] in chosen):
        proc = run_cli(*_args(tmp_path, *overrides))
        assert proc.returncode == 2, proc
        assert_one_error_line(proc.stderr, start)
    assert not list(tmp_path.rglob("*"))
    proc = run_cli("stage=fit", "mpc.candidate=shifted", "--cfg", "job")
    assert proc.returncode == 0 and "candidate: shifted" in proc.stdout, proc.stderr
    assert run_cli("--help").returncode == 0


def test_multirun_still_runs_and_its_errors_are_one_line(tmp_path):
    ok = run_cli("-m", *_args(f"{tmp_path}/ok/s" + "${seed}"), "seed=0,1", f"hydra.sweep.dir={tmp_path}/sweep")
    assert ok.returncode == 0, ok.stderr
    for seed in (0, 1):
        assert (tmp_path / "ok" / f"s{seed}" / "data" / "pendulum" / "collect" / "phase.parquet").is_file()
    bad = run_cli("-m", *_args(tmp_path / "bad"), "seed=0,1", "mpc.horizn=3", f"hydra.sweep.dir={tmp_path}/sweep2")
    assert bad.returncode == 2
    assert_one_error_line(bad.stderr, "error: mpc.horizn: ")
    assert not (tmp_path / "bad").exists()


def test_a_sweep_validates_one_job_per_kind_and_a_bad_value_still_fails_it(tmp_path, monkeypatch):
    """The sweeper (hydra_plugins/diffgp_sweeper) composes one job per kind before launching: a
    sweep over seeds composes once there, a sweep over two systems twice; a value only one job
    carries is refused by that job's own composition, and the sweep exits 2 with its one line."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra_plugins.diffgp_sweeper import DiffgpSweeper, job_kind

    groups = {"system", "experiment", "hydra/launcher"}
    same = [job_kind([f"seed={k}", "system=pendulum", "mpc.horizon=9"], groups.__contains__) for k in range(3)]
    assert same[0] == same[1] == same[2]
    assert job_kind(["seed=0", "system=segway_sim"], groups.__contains__) != same[0]
    assert job_kind(["seed=0", "system=pendulum"], groups.__contains__) != same[0]  # another key set
    assert job_kind(["+experiment=pendulum_seeds", "~system.datasets.phase"], groups.__contains__) == (
        "+experiment=pendulum_seeds", "~system.datasets.phase")

    composed = []
    monkeypatch.setattr(BasicSweeper, "validate_batch_is_legal", lambda self, batch: composed.extend(batch))
    sweeper = DiffgpSweeper(max_batch_size=None)
    sweeper.hydra_context = type("Context", (), {"config_loader": type("Loader", (), {
        "repository": type("Repo", (), {"group_exists": staticmethod(groups.__contains__)})()})()})()
    sweeper.validate_batch_is_legal([["seed=0", "system=pendulum"], ["seed=1", "system=pendulum"],
                                     ["seed=0", "system=segway_sim"], ["seed=1", "system=segway_sim"]])
    assert composed == [["seed=0", "system=pendulum"], ["seed=0", "system=segway_sim"]]

    bad = run_cli("-m", *_args(f"{tmp_path}/s" + "${seed}"), "seed=0,1", "system.datasets.swingup.n=12,abc",
                  f"hydra.sweep.dir={tmp_path}/sweep")
    assert bad.returncode == 2
    assert_one_error_line(bad.stderr, "error: system.datasets.swingup.n: Value 'abc' of type 'str' could not be "
                                      "converted to Integer")


def test_the_installed_entry_point_finds_the_sweeper_from_anywhere(tmp_path):
    """`diffgp -m` (the console script) from outside the checkout, with no PYTHONPATH: the
    sweeper of conf/config.yaml is found through the installed package (hydra_plugins/), and a
    two-job sweep writes both jobs' data."""
    import os
    import subprocess
    import sys

    script = Path(sys.executable).parent / "diffgp"
    assert script.is_file(), f"{script}: the console script is missing (reinstall: pip install -e .)"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([str(script), "-m", *_args(f"{tmp_path}/s" + "${seed}"), "seed=0,1",
                           f"hydra.sweep.dir={tmp_path}/sweep"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for seed in (0, 1):
        assert (tmp_path / f"s{seed}" / "data" / "pendulum" / "collect" / "phase.parquet").is_file()


@pytest.mark.parametrize(("good", "bad", "line"), [
    ("restarts: 5", "restart: 5", "model.restart: Key 'restart' not in 'ModelConfig' (in model/gp)"),
    ("max_iter: 200", "max_iter: lots", "model.max_iter: Value 'lots' of type 'str' could not be converted"),
    ("restarts: 5", "restarts: [5", "{conf}/model/gp.yaml: malformed YAML at line "),
])
def test_an_error_in_a_config_file_is_one_line(tmp_path, good, bad, line):
    """What the entry point prints for a broken YAML file of the composition (cli.describe)."""
    from conftest import compose_config

    from pipeline.cli import describe

    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    gp = conf / "model" / "gp.yaml"
    gp.write_text(gp.read_text().replace(good, bad, 1))
    with pytest.raises(Exception) as err:
        with compose_config(["stage=fit"], config_dir=conf):
            pass
    text = describe(err.value)
    assert text.startswith(line.format(conf=conf)) and "\n" not in text, text


# --- 2. an artifact of another system's layout -------------------------------------------------
@pytest.fixture(scope="module")
def pendulum_transitions(tmp_path_factory):
    root = tmp_path_factory.mktemp("pendulum")
    assert run_main(*_args(root)).code == 0
    return root / "data" / "pendulum" / "collect" / "swingup.parquet"


@pytest.mark.parametrize(("stage", "folder", "drop_names"), [("fit", "cluster", False), ("cluster", "collect", False),
                                                              ("fit", "cluster", True)])
def test_pendulum_transitions_where_the_segway_reads(tmp_path, pendulum_transitions, stage, folder, drop_names):
    """Named by their state names, or (without them) by the width of x."""
    target = tmp_path / "data" / "segway_sim" / folder / "goals.parquet"
    target.parent.mkdir(parents=True)
    if drop_names:
        art = artifacts.read_artifact(pendulum_transitions, artifacts.TRANSITIONS)
        meta = {k: v for k, v in art.meta.items() if k not in ("state_names", "input_names")}
        artifacts.write_artifact(target, art.frame, artifacts.TRANSITIONS, config={}, meta=meta)
    else:
        shutil.copyfile(pendulum_transitions, target)
    before = tree(tmp_path)
    result = run_main(f"stage={stage}", "system=segway_sim", f"paths.data={tmp_path}/data", "model.restarts=1")
    assert result.code == 2
    line = assert_one_error_line(result.stderr, f"error: {target}: ")
    assert ("column 'x' holds 2 values per row" if drop_names else "['theta', 'theta_dot']") in line
    assert tree(tmp_path) == before  # nothing written, the input untouched


# --- 3. clustering inputs too large for Ward linkage ------------------------------------------
def _rows(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    u = rng.normal(size=(n, 1))
    return x, u, x + 0.1 * rng.normal(size=(n, 3))


def test_ward_runs_on_at_most_max_rows_evenly_spaced_rows(monkeypatch):
    import pipeline.clustering as clustering

    seen = []
    real = clustering.linkage
    monkeypatch.setattr(clustering, "linkage", lambda z, **kw: seen.append(z.shape) or real(z, **kw))
    x, u, xn = _rows(1000)
    keep = reduce_transitions(x, u, xn, "agglomerative", 20, max_rows=200)
    assert seen == [(200, 7)]
    assert len(keep) == 20 and np.all(np.diff(keep) > 0)
    spaced = set(np.round(np.linspace(0, 999, 200)).astype(int))
    assert set(keep) <= spaced  # real rows of the evenly spaced subset
    np.testing.assert_array_equal(keep, reduce_transitions(x, u, xn, "agglomerative", 20, max_rows=200))


def test_below_the_limit_every_row_takes_part():
    x, u, xn = _rows(300, seed=1)
    np.testing.assert_array_equal(reduce_transitions(x, u, xn, "agglomerative", 15),
                                  reduce_transitions(x, u, xn, "agglomerative", 15, max_rows=300))
    assert not np.array_equal(reduce_transitions(x, u, xn, "agglomerative", 15),
                              reduce_transitions(x, u, xn, "agglomerative", 15, max_rows=100))


def test_a_long_log_clusters_in_bounded_memory():
    """100 000 rows (Ward on all would hold 40 GB of distances): done, well under 1 GB more."""
    import subprocess
    import sys

    code = ("import numpy as np, resource; from pipeline.clustering import reduce_transitions\n"
            "rng = np.random.default_rng(0); x = rng.normal(size=(100_000, 7)); u = rng.normal(size=(100_000, 2))\n"
            "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "keep = reduce_transitions(x, u, x + 0.01 * rng.normal(size=x.shape), 'agglomerative', 130)\n"
            "print(len(keep), (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) * 1024)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    kept, grown = map(float, out.split())
    assert kept == 130 and grown < 1e9, out
