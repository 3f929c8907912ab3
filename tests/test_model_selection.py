"""gp_select: the one-step score against its formula, the choice and its fallbacks, and the
production path (fit writes a copy of the chosen record; evaluate's shared closed loop is the one
gp_select runs on its own, bit for bit)."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import polars as pl
import pytest

from conftest import compose_config, fit_settings, periodic_targets, run_main

from pipeline.config import SELECT_CANDIDATES, SelectFallback
from pipeline.errors import ArtifactError
from pipeline.gp.fit import fit_gps
from pipeline.gp.posterior import GPPosterior
from pipeline.model_selection import (LEAVE_ONE_OUT, LOO_CRITERION, left_out_rows, loo_residuals, loo_score,
                                      one_step_score, select_model)
from pipeline.records import GPModel, Rollout
from pipeline.systems.base import wrap_angle


class Linear:
    """x⁺ = A x + B u: a model with ``predict``."""

    def __init__(self, A, B):
        self.A, self.B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)

    def predict(self, x, u):
        return x @ self.A.T + u @ self.B.T


def _data(n=200, seed=0):
    rng = np.random.default_rng(seed)
    x, u = rng.normal(size=(n, 2)), rng.normal(size=(n, 1))
    truth = Linear([[1.0, 0.05], [-0.3, 0.98]], [[0.0], [0.1]])
    return x, u, truth.predict(x, u), truth


def test_the_score_is_the_mean_normalised_one_step_rms_with_angles_wrapped():
    x, u, x_next, truth = _data()
    model = Linear(truth.A + 0.02, truth.B)
    e = model.predict(x, u) - x_next
    d = x_next - x
    e[:, 0], d[:, 0] = wrap_angle(e[:, 0]), wrap_angle(d[:, 0])
    expected = np.mean(np.sqrt(np.mean(e**2, axis=0)) / d.std(axis=0))
    assert one_step_score(model, x, u, x_next, [0]) == pytest.approx(expected, rel=1e-12)
    assert one_step_score(truth, x, u, x_next, [0]) < 1e-12


def test_the_lower_left_out_error_is_chosen_and_scored():
    x, u, x_next, truth = _data()
    worse = Linear(truth.A + 0.05, truth.B)
    for order in (("gp", "gp_affine"), ("gp_affine", "gp")):
        candidates = dict(zip(order, (worse, truth)))
        sel = select_model(candidates, x, u, x_next, min_left_out=20, fallback="gp")
        assert sel.chosen == order[1] and sel.n_left_out == 200
        assert sel.scores[order[0]] > 0.01 > 1e-12 > sel.scores[order[1]]
        assert sel.reason == "lowest left-out one-step error"
    tie = select_model({"gp": truth, "gp_affine": truth}, x, u, x_next, min_left_out=20, fallback="gp_affine")
    assert tie.chosen == "gp"  # a tie keeps the first candidate


def test_too_few_left_out_rows_or_no_finite_score_falls_back():
    x, u, x_next, truth = _data(n=10)
    sel = select_model({"gp": truth, "gp_affine": truth}, x, u, x_next, min_left_out=11, fallback="gp_affine")
    assert sel.chosen == "gp_affine" and sel.scores == {"gp": None, "gp_affine": None}
    assert sel.reason.startswith("fallback: 10 left-out transitions")
    blown = Linear(np.full((2, 2), np.inf), truth.B)
    sel = select_model({"gp": blown, "gp_affine": truth}, x, u, x_next, min_left_out=5, fallback="gp")
    assert sel.chosen == "gp_affine"  # a non-finite score never wins
    sel = select_model({"gp": blown, "gp_affine": blown}, x, u, x_next, min_left_out=5, fallback="gp")
    assert sel.chosen == "gp" and sel.reason.startswith("fallback: no candidate")
    one_state = Linear([[np.inf, 0.0], truth.A[1]], truth.B)  # only x0's prediction overflows
    assert not np.isfinite(one_step_score(one_state, x, u, x_next))  # the state is not skipped
    worse = Linear(truth.A + 0.05, truth.B)
    sel = select_model({"gp": one_state, "gp_affine": worse}, x, u, x_next, min_left_out=5, fallback="gp")
    assert sel.chosen == "gp_affine"
    with pytest.raises(ValueError, match="fallback 'affine'"):
        select_model({"gp": truth}, x, u, x_next, min_left_out=1, fallback="affine")


@pytest.fixture(scope="module", params=["constant", "affine"])
def fitted(request):
    """A GP posterior (constant or affine prior mean) fitted on 25 periodic-target rows."""
    s, y = periodic_targets(25, seed=4)
    hypers, y_mean, y_std, _ = fit_gps(s, y, [0], [1, 2], fit_settings(
        restarts=1, max_iter=60, noise_floor=1e-4, mean=request.param,
        lengthscale_bounds=[0.1, np.inf] if request.param == "affine" else None))
    return s, y, hypers, y_mean, y_std, GPPosterior(s, y, hypers, y_mean, y_std)


def test_leave_one_out_residuals_are_the_refits_without_each_row(fitted):
    """R&W eq. 5.12 against M refits: the same hyperparameters, prior mean and standardisation,
    conditioned on the other M − 1 rows, predicting the row left out."""
    s, y, hypers, y_mean, y_std, posterior = fitted
    brute = np.empty((y.shape[1], len(s)))
    for i in range(len(s)):
        rest = np.delete(np.arange(len(s)), i)
        without_i = GPPosterior(s[rest], y[rest], hypers, y_mean, y_std)
        brute[:, i] = y[i] - without_i.mean(s[i : i + 1])[0]
    np.testing.assert_allclose(loo_residuals(posterior), brute, rtol=1e-6, atol=1e-9 * np.abs(y).max())
    expected = np.mean(np.sqrt(np.mean(brute**2, axis=1)) / y.std(axis=0))
    assert loo_score(posterior, y) == pytest.approx(expected, rel=1e-6)


def test_with_too_few_left_out_rows_the_leave_one_out_error_chooses(fitted):
    s, y, hypers, y_mean, y_std, posterior = fitted
    x, u, x_next, truth = _data(n=10)
    # the same GP with the noise raised 1000-fold: a smoother, worse leave-one-out predictor
    blurred = GPPosterior(s, y, dataclasses.replace(hypers, noise=hypers.noise * 1e3), y_mean, y_std)
    assert loo_score(blurred, y) > loo_score(posterior, y)
    for order in (("gp", "gp_affine"), ("gp_affine", "gp")):
        training = dict(zip(order, ((blurred, y), (posterior, y))))
        sel = select_model({"gp": truth, "gp_affine": truth}, x, u, x_next, min_left_out=11, fallback=order[0],
                           training=training)
        assert sel.chosen == order[1] and sel.reason == LEAVE_ONE_OUT and sel.criterion == LOO_CRITERION
        assert sel.scores == {name: loo_score(*training[name]) for name in ("gp", "gp_affine")}
        assert sel.to_dict()["criterion"] == LOO_CRITERION
    # enough left-out rows: the left-out error decides, whatever the training rows say
    worse = Linear(truth.A + 0.05, truth.B)
    sel = select_model({"gp": truth, "gp_affine": worse}, x, u, x_next, min_left_out=10, fallback="gp_affine",
                       training={"gp": (blurred, y), "gp_affine": (posterior, y)})
    assert sel.chosen == "gp" and sel.reason == "lowest left-out one-step error"
    # a posterior whose residuals are not finite never wins; with none finite, the fallback
    nan_y = y.copy()
    nan_y[0, 0] = np.nan
    broken = GPPosterior(s, nan_y, hypers, y_mean, y_std)
    assert not np.isfinite(loo_score(broken, y))
    sel = select_model({"gp": truth, "gp_affine": truth}, x, u, x_next, min_left_out=11, fallback="gp",
                       training={"gp": (broken, y), "gp_affine": (blurred, y)})
    assert sel.chosen == "gp_affine" and sel.reason == LEAVE_ONE_OUT
    sel = select_model({"gp": truth, "gp_affine": truth}, x, u, x_next, min_left_out=11, fallback="gp_affine",
                       training={"gp": (broken, y), "gp_affine": (broken, y)})
    assert sel.chosen == "gp_affine" and sel.reason.startswith("fallback: 10 left-out transitions")


def test_left_out_rows_are_the_complement_of_the_training_rows():
    assert left_out_rows(6, np.array([4, 1])).tolist() == [0, 2, 3, 5]
    assert left_out_rows(3, np.array([0, 1, 2])).tolist() == []
    with pytest.raises(ValueError, match="index the 3 collected"):
        left_out_rows(3, np.array([3]))


def test_the_fallback_choices_are_the_candidates():
    assert tuple(m.value for m in SelectFallback) == SELECT_CANDIDATES


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory):
    """The pendulum's collect, cluster (34 -> 20 rows, 14 left out), fit and evaluate (gp,
    gp_affine, gp_select) in a scratch folder, as the DAG runs them."""
    root = tmp_path_factory.mktemp("select")
    common = [f"paths.data={root / 'data'}", f"paths.reports={root / 'reports'}", "system=pendulum",
              "model.restarts=2", "model.max_iter=60", "model.workers=1", "workers=1",
              "system.datasets.swingup.cluster=agglomerative", "system.datasets.swingup.n_clusters=20",
              "model.select_min_left_out=5", "system.closed_loop.duration_s=2.0",
              "system.closed_loop.models=[gp,gp_affine,gp_select]"]
    for stage in ("collect", "cluster", "fit", "evaluate"):
        result = run_main(f"stage={stage}", *common)
        assert result.code == 0, result.stderr
    return root, common, result


def test_fit_writes_a_copy_of_the_chosen_record_with_its_scores(pendulum_run):
    root, _, _ = pendulum_run
    fit = root / "data" / "pendulum" / "fit"
    select = GPModel.read(fit / "swingup.gp_select.parquet")
    sel = select.meta["selection"]
    assert sel["n_left_out"] == 14 and sel["reason"] == "lowest left-out one-step error"
    records = {m: GPModel.read(fit / f"swingup{'' if m == 'gp' else '.' + m}.parquet") for m in SELECT_CANDIDATES}
    chosen = records[sel["chosen"]]
    assert np.array_equal(select.s, chosen.s) and np.array_equal(select.y, chosen.y)
    assert {k: v for k, v in select.meta.items() if k != "selection"} == chosen.meta
    # the scores are each record's one-step error on the 14 collected rows the clustering left out
    from pipeline.records import Transitions

    collected = Transitions.read(root / "data" / "pendulum" / "collect" / "swingup.parquet")
    kept = Transitions.read(root / "data" / "pendulum" / "cluster" / "swingup.parquet")
    rows = np.setdiff1d(np.arange(len(collected)), kept.source_row)
    for name, record in records.items():
        expected = one_step_score(record.dynamics(), collected.x[rows], collected.u[rows], collected.x_next[rows], [0])
        assert sel["scores"][name] == pytest.approx(expected, rel=1e-12)
    assert sel["scores"][sel["chosen"]] == min(sel["scores"].values())


def test_fit_chooses_by_leave_one_out_with_too_few_left_out_rows(pendulum_run, tmp_path):
    """The same fit with 14 left-out rows, below select_min_left_out: each candidate scored by its
    closed-form leave-one-out error on the 20 training rows (or, select_loo off, the fallback)."""
    root, common, _ = pendulum_run
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    fit = data / "pendulum" / "fit"
    for select_loo, reason in ((True, LEAVE_ONE_OUT), (False, "fallback: 14 left-out transitions, fewer than 15")):
        result = run_main("stage=fit", *common, f"paths.data={data}", "model.select_min_left_out=15",
                          f"model.select_loo={str(select_loo).lower()}")
        assert result.code == 0, result.stderr
        select = GPModel.read(fit / "swingup.gp_select.parquet")
        sel = select.meta["selection"]
        assert sel["reason"] == reason and sel["n_left_out"] == 14
        records = {m: GPModel.read(fit / f"swingup{'' if m == 'gp' else '.' + m}.parquet") for m in SELECT_CANDIDATES}
        if select_loo:
            assert sel["criterion"] == LOO_CRITERION
            for name, record in records.items():
                assert len(record.s) == 20
                assert sel["scores"][name] == pytest.approx(loo_score(record.dynamics().posterior, record.y), rel=1e-12)
            assert sel["scores"][sel["chosen"]] == min(sel["scores"].values())
        else:
            assert sel["chosen"] == "gp_affine" and set(sel["scores"].values()) == {None}
        assert np.array_equal(select.s, records[sel["chosen"]].s)


def test_a_refit_without_the_optional_models_removes_their_earlier_records(pendulum_run, tmp_path):
    """A fit with gp_select, then the affine-mean GP, turned off leaves no record of them from the
    earlier run (which a reader could take for this fit's); the records it does write stay."""
    root, common, _ = pendulum_run
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    fit = data / "pendulum" / "fit"
    assert (fit / "swingup.gp_select.parquet").exists() and (fit / "swingup.gp_affine.parquet").exists()
    for off, removed in (("model.gp_select=false", "gp_select"), ("model.affine_mean_gp=false", "gp_affine")):
        result = run_main("stage=fit", *common, f"paths.data={data}", "system.closed_loop.models=[gp]", off)
        assert result.code == 0, result.stderr
        assert f"removed {fit / f'swingup.{removed}.parquet'}" in result.stdout
        assert not (fit / "swingup.gp_select.parquet").exists()
        assert (fit / "swingup.gp_affine.parquet").exists() == (removed == "gp_select")
        assert GPModel.read(fit / "swingup.parquet").meta == GPModel.read(
            root / "data" / "pendulum" / "fit" / "swingup.parquet").meta  # the GP itself: the same fit
        assert (fit / "swingup.affine.parquet").exists()


def test_the_least_squares_mean_gp_is_the_affine_baseline_plus_its_residual_gp(pendulum_run, tmp_path):
    """model.gp_affine_mean=least_squares: the gp_affine record's prior mean is the affine
    baseline's line on the record's own points (θ wraps: by its harmonic; the rates sloped, by the
    same ridge), up to the residuals' mean, and gp_select still chooses."""
    from pipeline.gp.least_squares_mean import fit_least_squares_mean
    from pipeline.records import AffineModel

    root, common, _ = pendulum_run
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    result = run_main("stage=fit", *common, f"paths.data={data}", "model.gp_affine_mean=least_squares")
    assert result.code == 0, result.stderr
    fit = data / "pendulum" / "fit"
    record = GPModel.read(fit / "swingup.gp_affine.parquet")
    affine = AffineModel.read(fit / "swingup.affine.parquet")
    assert record.meta["mean"] == "least_squares" and "least_squares mean" in result.stdout
    assert np.array_equal(record.s, affine.s) and np.array_equal(record.y, affine.y)  # the baseline's points
    hypers = record.meta["hypers"]
    periodic, period = hypers["periodic_dims"], hypers["period"][0][0]
    want, _ = fit_least_squares_mean(record.s, record.y, periodic, period, affine.meta["ridge"])
    mean = hypers["mean"]
    assert periodic == [0] and not np.any(mean["weight"][0][0]) and np.any(mean["sin"])  # θ wraps: its harmonic
    for key in ("weight", "sin", "cos"):
        np.testing.assert_array_equal(np.asarray(mean[key]), getattr(want, key).numpy())
    np.testing.assert_allclose(np.asarray(mean["bias"]), want.bias.numpy() + np.asarray(record.meta["y_mean"]),
                               rtol=0, atol=1e-15)
    assert GPModel.read(fit / "swingup.gp_select.parquet").meta["selection"]["chosen"] in SELECT_CANDIDATES


def test_the_shared_closed_loop_is_the_one_gp_select_runs_alone(pendulum_run, tmp_path):
    root, common, result = pendulum_run
    evaluate = root / "data" / "pendulum" / "evaluate"
    chosen = GPModel.read(root / "data" / "pendulum" / "fit" / "swingup.gp_select.parquet").meta["selection"]["chosen"]
    shared = Rollout.read(evaluate / "gp_select.parquet")
    assert shared.meta["same_run_as"] == chosen  # evaluate reused the chosen model's run
    assert "same_run_as" not in Rollout.read(evaluate / f"{chosen}.parquet").meta
    alone = tmp_path / "data"
    shutil.copytree(root / "data", alone)
    shutil.rmtree(alone / "pendulum" / "evaluate")
    again = run_main("stage=evaluate", *common, f"paths.data={alone}", "system.closed_loop.models=[gp_select]")
    assert again.code == 0, again.stderr
    ran = Rollout.read(alone / "pendulum" / "evaluate" / "gp_select.parquet")
    assert ran.to_frame().equals(shared.to_frame())  # the controller reads nothing else of the record
    frame = pl.read_parquet(evaluate / "gp_select.parquet")
    assert frame.height == len(shared.t) > 0


def _cfg(root, data=None):
    return compose_config([f"paths.data={data or root / 'data'}", "system=pendulum"])


def test_shared_runs_map_the_tightened_name_too_and_refuse_a_stale_copy(pendulum_run, tmp_path):
    from stages import factories

    root, _, _ = pendulum_run
    chosen = GPModel.read(root / "data" / "pendulum" / "fit" / "swingup.gp_select.parquet").meta["selection"]["chosen"]
    names = ["gp", "gp_affine", "gp_select", "gp_tight", "gp_affine_tight", "gp_select_tight"]
    with _cfg(root) as cfg:
        assert factories.shared_closed_loops(cfg, names, "swingup") == {
            "gp_select": chosen, "gp_select_tight": f"{chosen}_tight"}
        assert factories.shared_closed_loops(cfg, ["gp_select", "affine"], "swingup") == {}  # its choice did not run
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    fit = data / "pendulum" / "fit"
    other = next(m for m in SELECT_CANDIDATES if m != chosen)
    name = {m: f"swingup{'' if m == 'gp' else '.' + m}.parquet" for m in SELECT_CANDIDATES}
    shutil.copyfile(fit / name[other], fit / name[chosen])  # the chosen record refitted since: gp_select is stale
    with _cfg(root, data) as cfg, pytest.raises(ArtifactError, match="stale gp_select"):
        factories.shared_closed_loops(cfg, names, "swingup")


def test_the_segway_report_marks_gp_select_only_where_it_was_chosen_on_the_held_out_rows():
    """The held-out one-step row: gp_select's cell is kept out of the verdict when that very score
    chose it (its record's selection reason), and scored like the others when the leave-one-out
    error or the fallback did, whatever the number of held-out rows."""
    from stages.report_segway import _comparison_rows

    run = {"goals_reached": 5, "fell": False, "success": True, "final_distance_m": 0.5}
    with compose_config(["system=segway_sim", "stage=report"]) as cfg:
        models = ["gp", "gp_affine", "gp_select", "affine"]
        for n_held_out, chosen_on_them in ((30, True), (30, False), (5, False)):
            rms = {"n_held_out": n_held_out, "gp_select_chosen_on_held_out": chosen_on_them,
                   **{f"{m}_held_out_normalised": 0.1 + i / 100 for i, m in enumerate(models)}}
            m = {"goals_total": 5, "n_train": 12, "prediction_rms": rms, **{name: run for name in models}}
            held = next(r for r in _comparison_rows(cfg, m, models) if r.key == "held_out_one_step_error")
            assert held.cells["gp_select"].endswith("(chosen on these rows)") is chosen_on_them
            assert ("gp_select" in held.score) is not chosen_on_them
