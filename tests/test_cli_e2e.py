"""End to end through the real CLI: every stage at toy size, errors, help, repeatability."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import compose_config, run_cli

from pipeline import artifacts
from pipeline.metrics import within_tolerance

# Toy sizes: 12 transitions per dataset, an 8×8 phase grid, 0.5 s (10 steps) of closed loop.
TINY = ["system.datasets.phase.n=12", "system.datasets.swingup.n=12", "system.phase.grid=8",
        "system.closed_loop.duration_s=0.5", "model.restarts=1", "model.max_iter=30", "mpc.horizon=8",
        "mpc.first_step_iterations=2"]
ORDER = ["collect", "cluster", "fit", "derive", "evaluate", "report"]
METRIC_KEYS = ["phase.rms_error", "phase.rms_true_field", "phase.rel_rms_error", "swingup.gp.success",
               "swingup.gp.time_to_upright_s", "swingup.gp.mean_one_step_error", "swingup.true.success",
               "swingup.true.time_to_upright_s", "n_train.phase", "n_train.swingup"]


def _paths(root: Path) -> list[str]:
    return [f"paths.data={root}/data", f"paths.reports={root}/reports"]


def _args(stage: str, root: Path, *extra: str) -> list[str]:
    return [f"stage={stage}", "system=pendulum", *_paths(root), *TINY, *extra]


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """Run the stages in order once; later stages only run if the earlier ones succeeded."""
    root = tmp_path_factory.mktemp("e2e")
    procs = {}
    for stage in ORDER:
        procs[stage] = run_cli(*_args(stage, root))
        if procs[stage].returncode != 0:
            break
    with compose_config(["stage=collect", "system=pendulum", *_paths(root), *TINY]) as cfg:
        yield root, cfg, procs


def _expected(cfg, stage: str):
    """(path, schema) of each artifact the stage writes, from the catalog (pipeline/catalog.py)."""
    from pipeline.catalog import Catalog

    catalog = Catalog.of(cfg)

    datasets = list(cfg.system.datasets)
    models = [str(m).lower() for m in cfg.system.closed_loop.models]
    return {
        "collect": [(catalog.transitions(d), artifacts.TRANSITIONS) for d in datasets],
        "cluster": [(catalog.clustered(d), artifacts.TRANSITIONS) for d in datasets],
        "fit": [(catalog.gp_model(d), artifacts.GP_MODEL) for d in datasets]
               + [(catalog.gp_affine_model(d), artifacts.GP_MODEL) for d in datasets]
               + [(catalog.affine_model(d), artifacts.AFFINE_MODEL) for d in datasets],
        "derive": [(catalog.derived("phase"), artifacts.AFFINE_GRID)],
        "evaluate": [(catalog.rollout(m), artifacts.CLOSED_LOOP) for m in models]
                    + [(catalog.timing(m), artifacts.STEP_TIMING) for m in models],
    }[stage]


def _ran(procs, stage):
    if stage not in procs:
        pytest.fail(f"stage {stage} did not run: an earlier stage failed")
    proc = procs[stage]
    assert proc.returncode == 0, f"stage={stage} exited {proc.returncode}:\n{proc.stderr[-3000:]}"


@pytest.mark.parametrize("stage", ORDER[:-1])
def test_stage_writes_its_artifacts(chain, stage):
    root, cfg, procs = chain
    _ran(procs, stage)
    for path, schema in _expected(cfg, stage):
        assert path.is_file(), path
        assert str(path).startswith(str(root))
        art = artifacts.read_artifact(path, schema)
        assert art.frame.height > 0


def test_artifact_contents(chain):
    root, cfg, procs = chain
    for stage in ORDER[:-1]:
        _ran(procs, stage)
    from pipeline.catalog import Catalog
    from stages import factories

    catalog = Catalog.of(cfg)
    for d in ("phase", "swingup"):
        col = artifacts.read_artifact(catalog.transitions(d), artifacts.TRANSITIONS)
        clu = artifacts.read_artifact(catalog.clustered(d), artifacts.TRANSITIONS)
        assert col.frame.height == 12 and clu.frame.height == 12  # passthrough
        assert col.meta["period"] == cfg.system.datasets[d].period
        assert clu.provenance["inputs"] == {catalog.transitions(d).as_posix():
                                           artifacts.sha256_file(catalog.transitions(d))}
        fit = artifacts.read_artifact(catalog.gp_model(d), artifacts.GP_MODEL)
        assert artifacts.to_numpy(fit.frame, "s").shape == (12, len(cfg.system.datasets[d].gp_inputs))
        x, xn = artifacts.to_numpy(clu.frame, "x"), artifacts.to_numpy(clu.frame, "x_next")
        np.testing.assert_array_equal(artifacts.to_numpy(fit.frame, "y"), xn - x)
    # the collected phase data really is the pendulum: x_next ≈ RK4 step, unactuated
    col = artifacts.read_artifact(catalog.transitions("phase"), artifacts.TRANSITIONS)
    x, u, xn = (artifacts.to_numpy(col.frame, c) for c in ("x", "u", "x_next"))
    np.testing.assert_array_equal(u, 0.0)
    ode = factories.system_model(cfg).step_numpy(x, u, 0.01, 100)
    np.testing.assert_allclose(xn, ode, rtol=0, atol=2e-4)
    grid = artifacts.read_artifact(catalog.derived("phase"), artifacts.AFFINE_GRID)
    assert grid.frame.height == 8 * 8
    ev = artifacts.read_artifact(catalog.rollout("true"), artifacts.CLOSED_LOOP)
    assert ev.frame.height == 10
    np.testing.assert_allclose(np.abs(artifacts.to_numpy(ev.frame, "u")).max(), 0.6, atol=1e-6)  # saturates


def test_fit_writes_the_affine_mean_gp_beside_the_gp(chain):
    """The gp_affine record: the same points as the GP, the affine mean, every lengthscale in the
    configured band (× its input's training std), and the GP's own record unchanged in kind."""
    from pipeline.catalog import Catalog
    from pipeline.records import GPModel

    root, cfg, procs = chain
    _ran(procs, "fit")
    catalog, lo = Catalog.of(cfg), float(cfg.model.lengthscale_bounds.affine[0])
    for d in cfg.system.datasets:
        plain, affine = GPModel.read(catalog.gp_model(d)), GPModel.read(catalog.gp_affine_model(d))
        assert plain.meta["mean"] == "constant" and affine.meta["mean"] == "affine"
        np.testing.assert_array_equal(plain.s, affine.s)
        np.testing.assert_array_equal(plain.y, affine.y)
        assert np.min(affine.meta["lengthscales_in_spread"]) >= lo * (1 - 1e-6)


def _get(obj, dotted):
    for part in dotted.split("."):
        assert isinstance(obj, dict) and part in obj, f"metrics.json lacks '{dotted}'"
        obj = obj[part]
    return obj


def test_report_metrics(chain):
    root, cfg, procs = chain
    _ran(procs, "report")
    metrics_path = root / "reports" / "pendulum" / "metrics.json"
    assert metrics_path.is_file()
    metrics = json.loads(metrics_path.read_text())
    for key in METRIC_KEYS:
        _get(metrics, key)
    assert _get(metrics, "n_train.phase") == 12 and _get(metrics, "n_train.swingup") == 12
    assert isinstance(_get(metrics, "swingup.gp.success"), bool)
    # the phase numbers are those of the derive artifact
    from pipeline.catalog import Catalog

    catalog = Catalog.of(cfg)

    grid = artifacts.read_artifact(catalog.derived("phase"), artifacts.AFFINE_GRID)
    for key in ("rms_error", "rms_true_field", "rel_rms_error"):
        assert _get(metrics, f"phase.{key}") == pytest.approx(grid.meta[key], rel=1e-12)
    assert _get(metrics, "phase.rel_rms_error") == pytest.approx(
        _get(metrics, "phase.rms_error") / _get(metrics, "phase.rms_true_field"), rel=1e-12)
    assert (root / "reports" / "pendulum" / "report.md").is_file()
    # the comparison's verdict follows the swing-up flags of the learned models
    row = _get(metrics, "where_gp_helps.swingup")
    flags = {m: _get(metrics, f"swingup.{m}.success") for m in ("gp", "gp_affine", "gp_select", "affine")}
    assert row["success"] == {**flags, "true": _get(metrics, "swingup.true.success")}
    expected = ("a line already does this" if flags["affine"]
                else "needs the GP" if flags["gp"] or flags["gp_affine"] or flags["gp_select"]
                else "no learned model does this")
    assert row["verdict"].startswith(expected)
    assert "## Where the GP helps" in (root / "reports" / "pendulum" / "report.md").read_text()
    phase = _get(metrics, "where_gp_helps.phase_accuracy")  # each fitted model's derived field, scored
    assert set(phase["score"]) == {"gp", "gp_affine", "gp_select", "affine"}
    assert phase["score"]["gp"] == pytest.approx(_get(metrics, "phase.rel_rms_error"), rel=1e-12)
    headline = json.loads((root / "reports" / "pendulum" / "headline.json").read_text())
    assert headline["swingup"] == {m: row["success"][m] for m in row["success"]}


def test_wrong_schema_input_is_a_one_line_error(chain, tmp_path):
    root, cfg, procs = chain
    _ran(procs, "fit")
    from pipeline.catalog import Catalog

    copy = tmp_path / "copy"
    shutil.copytree(root / "data", copy / "data")
    with compose_config(["system=pendulum", f"paths.data={copy}/data", *TINY]) as c2:
        catalog = Catalog.of(c2)
        target = catalog.clustered("phase")
        shutil.copyfile(catalog.gp_model("phase"), target)  # a gp_model where transitions belong
    proc = run_cli(*_args("fit", copy))
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and str(target) in lines[0]
    assert "transitions" in lines[0] and "gp_model" in lines[0]


def test_missing_input_is_a_one_line_error(tmp_path):
    proc = run_cli(*_args("fit", tmp_path))
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "artifact not found" in lines[0]


def test_unknown_stage_exits_nonzero(tmp_path):
    proc = run_cli("stage=nope", "system=pendulum", *_paths(tmp_path))
    assert proc.returncode != 0
    assert "nope" in proc.stderr
    # a stage name that composes but is not a stage: the pipeline's own error
    proc = run_cli("stage=collect", "stage.name=nope", "system=pendulum", *_paths(tmp_path))
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: stage.name: Invalid value 'nope'")
    assert not (tmp_path / "data").exists()


def test_help_lists_the_stages():
    from stages import STAGES

    proc = run_cli("--help")
    assert proc.returncode == 0
    for stage in (*STAGES, "all"):
        assert f"  {stage} " in proc.stdout, stage


def test_collect_twice_is_byte_identical(tmp_path):
    """Two runs of stage=collect into two directories (back to back, same code) give the same bytes."""
    from pipeline.catalog import Catalog

    runs = [tmp_path / "one", tmp_path / "two"]
    for root in runs:
        run_cli(*_args("collect", root), check=True)
    files = []
    for root in runs:
        with compose_config(["system=pendulum", *_paths(root), *TINY]) as cfg:
            catalog = Catalog.of(cfg)
            files.append({d: catalog.transitions(d) for d in cfg.system.datasets})
    assert files[0].keys() == files[1].keys() and len(files[0]) == 2
    for d, first in files[0].items():
        second = files[1][d]
        assert first != second and first.read_bytes() == second.read_bytes(), d


@pytest.mark.slow
def test_default_swingup_with_true_model_succeeds(tmp_path):
    """The default task (6 s from hanging, horizon 30) with the analytic model swings up and holds."""
    proc = run_cli("stage=evaluate", "system=pendulum", *_paths(tmp_path), "system.closed_loop.models=[true]",
                   timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    from pipeline.catalog import Catalog

    with compose_config(["system=pendulum", *_paths(tmp_path)]) as cfg:
        catalog = Catalog.of(cfg)
        art = artifacts.read_artifact(catalog.rollout("true"), artifacts.CLOSED_LOOP)
        task = cfg.system.closed_loop
        target, tolerance = list(task.target), list(task.tolerance)
        assert not catalog.rollout("gp").exists()
    assert art.meta["success"] is True
    t_up = art.meta["time_to_target_s"]
    assert t_up is not None and 0.5 < t_up < 6.0
    x_next = artifacts.to_numpy(art.frame, "x_next")
    inside = within_tolerance(x_next, target, tolerance, [0])
    t = art.frame["t"].to_numpy()
    assert inside[t + 0.05 >= t_up - 1e-9].all()  # independent check: holds from t_up to the end
    assert np.abs(artifacts.to_numpy(art.frame, "u")).max() <= 0.6 + 1e-6  # input bound respected
    assert art.frame.height == 120


def test_bench_writes_the_records_the_issue_names(chain):
    """stage=bench at toy size: a `steps` record per (M, N), a `fit` record per (M, workers), the
    ratio taken over the states both paths were timed on, and the machine beside the figures."""
    root, _, procs = chain
    _ran(procs, "evaluate")
    out = root / "bench.json"
    proc = run_cli(*_args("bench", root, "bench.M=[8,100]", "bench.N=[4,6]", "bench.steps=6",
                          "bench.paper_steps=3", "bench.fit_M=[10]", "bench.fit_restarts=1",
                          f"bench.output={out}"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(out.read_text())
    steps = result["steps"]
    assert [(r["M"], r["N"]) for r in steps] == [(8, 4), (8, 6), (12, 4), (12, 6)]  # M capped at the 12 rows
    for r in steps:
        assert {"M", "N", "fast_median_ms", "fast_p99_ms", "paper_median_ms", "ratio"} <= set(r)
        assert r["fast_form"] == "condensed" and r["fast_median_ms"] == r["condensed_median_ms"]
        assert 0 < r["fast_median_ms"] <= r["fast_p99_ms"] and r["sparse_median_ms"] > 0
        assert r["ratio"] == pytest.approx(r["paper_median_ms"] / r["fast_median_same_states_ms"])
        # checked against the Clarabel reference on the timed states
        assert r["fast_max_input_diff"] == r["condensed_max_input_diff"] <= 1e-6  # the issue's bound
        assert {"sparse_max_input_diff", "paper_max_input_diff"} <= set(r)
        # every reference the diffs were taken against is Clarabel's polished optimum
        assert r["condensed_reference_unpolished"] == r["sparse_reference_unpolished"] == r["paper_reference_unpolished"] == 0
    fits = result["fit"]
    assert [(f["M"], f["engine"], f["workers"]) for f in fits] == [
        (10, "gpytorch", 1), (10, "gpytorch", 2), (10, "closed_form", 1), (10, "closed_form", 2), (10, "batched", 1)]
    assert all(f["restarts"] == 1 and f["seconds"] > 0 and f["same_as_one_worker"] for f in fits)
    assert fits[0]["loss_gap_to_gpytorch"] == [0.0] * fits[0]["outputs"]
    assert all(len(f["loss_gap_to_gpytorch"]) == f["outputs"] and np.isfinite(f["loss_gap_to_gpytorch"]).all()
               for f in fits)
    machine = result["machine"]
    assert machine["blas_threads"] == 1 and machine["torch_threads"] == 1
    assert {"torch", "gpytorch", "osqp", "cvxpy", "numpy"} <= set(machine["packages"])


def test_bench_rejects_an_unknown_qp_form(tmp_path):
    proc = run_cli("stage=bench", "system=pendulum", *_paths(tmp_path), "bench.fast_form=dense")
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: bench.fast_form: Invalid value 'dense', expected one of [sparse")
