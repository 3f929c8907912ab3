"""stage=ablations: success rates over seeds with Wilson intervals, from a multirun's folders.

The Wilson interval against its closed forms; the stage on a synthetic sweep (rollouts whose
outcomes are set by the test) against counts done by hand; an unfinished job is one error line.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import assert_one_error_line, run_main, tree

from pipeline.catalog import Catalog
from pipeline.metrics import wilson_interval
from pipeline.records import PushSweep, Rollout
from stages.ablations import largest_reliable_impulse, smallest_reliable_n

Z = 1.959963984540054


def test_wilson_interval_matches_its_closed_forms():
    # k = 0: [0, z²/(n + z²)]; k = n: [n/(n + z²), 1]; k = n/2: centred on 1/2 with half-width
    # z √(n/4 + z²/4) / (n + z²).
    for n in (1, 10, 37):
        assert wilson_interval(0, n) == pytest.approx((0.0, Z * Z / (n + Z * Z)), abs=1e-12)
        assert wilson_interval(n, n) == pytest.approx((n / (n + Z * Z), 1.0), abs=1e-12)
    half = Z * math.sqrt(10 / 4 + Z * Z / 4) / (10 + Z * Z)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-12)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)  # the textbook value
    lo, hi = wilson_interval(3, 20)
    assert lo < 3 / 20 < hi and 0 < lo and hi < 1
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_smallest_reliable_n_needs_every_larger_n_to_hold():
    rows = [{"n": n, "rate": r} for n, r in [(6, 0.0), (8, 0.95), (12, 0.8), (20, 0.9), (34, 1.0)]]
    assert smallest_reliable_n(rows, 0.9) == 20  # 8 reaches 90 % but 12 falls back
    assert smallest_reliable_n(rows, 1.0) == 34
    assert smallest_reliable_n([{"n": 6, "rate": 0.5}], 0.9) is None


def _rollout(success: bool, time: float | None) -> Rollout:
    n, nx, nu = 3, 2, 1
    zeros = np.zeros((n, nx))
    return Rollout(t=np.arange(n) * 0.05, x=zeros, u=np.zeros((n, nu)), x_next=zeros, x_pred_next=zeros, x_ref=zeros,
                   goals_reached=np.zeros(n, dtype=int), plan_x=np.zeros((n, 4, nx)), plan_u=np.zeros((n, 3, nu)),
                   status=["solved"] * n, fell=False, goals_total_reached=0, period=0.05)


# (n, seed) -> model -> time to upright (None: no swing-up)
OUTCOMES = {(6, 0): {"gp": None, "affine": None}, (6, 1): {"gp": 2.5, "affine": None},
            (6, 2): {"gp": None, "affine": None},
            (20, 0): {"gp": 2.3, "affine": None}, (20, 1): {"gp": 2.4, "affine": 3.0},
            (20, 2): {"gp": 2.6, "affine": None}}


def _sweep(root, outcomes=OUTCOMES):
    for (n, seed), models in outcomes.items():
        job = Catalog(root / f"n_{n}" / f"seed_{seed}", root, "pendulum")
        for model, time in models.items():
            _rollout(time is not None, time).write(job.rollout(model), config={},
                                                   meta={"success": time is not None, "time_to_target_s": time})
    return root


def test_the_stage_counts_each_model_s_successes_per_n_over_the_seeds(tmp_path):
    sweep = _sweep(tmp_path / "sweep")
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={sweep}", f"paths.reports={reports}",
                      "ablations.success_target=0.6", "ablations.push_sweep=null",
                      "ablations.pendulum_designs=null")
    assert result.code == 0, result
    m = json.loads((reports / "ablations" / "metrics.json").read_text())["pendulum_swingup_vs_n"]
    assert m["grid_n"] == [6, 20] and m["seeds"] == [0, 1, 2]
    gp, affine = m["curves"]["gp"], m["curves"]["affine"]
    assert [(r["n"], r["successes"], r["trials"]) for r in gp] == [(6, 1, 3), (20, 3, 3)]
    assert [r["successes"] for r in affine] == [0, 1]
    assert gp[0]["wilson_95"] == pytest.approx(list(wilson_interval(1, 3)))
    assert gp[1]["median_time_s"] == pytest.approx(2.4) and gp[0]["median_time_s"] == pytest.approx(2.5)
    assert affine[0]["median_time_s"] is None
    assert m["smallest_reliable_n"] == {"gp": 20, "affine": None}
    csv = (reports / "ablations" / "pendulum_data_curve.csv").read_text().splitlines()
    assert csv[0] == "n,gp,affine" and csv[1].startswith("6,0.333")
    md = (reports / "ablations" / "report.md").read_text()
    assert "| 6 | 1/3 (" in md and "needs the GP" in md


def test_an_unfinished_job_is_one_error_line_and_nothing_is_written(tmp_path):
    sweep = _sweep(tmp_path / "sweep")
    (sweep / "n_20" / "seed_3").mkdir()  # a job that wrote nothing
    before = tree(tmp_path)
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={sweep}",
                      f"paths.reports={tmp_path / 'reports'}", "ablations.push_sweep=null",
                      "ablations.pendulum_designs=null")
    assert result.code == 2
    assert "n_20/seed_3" in assert_one_error_line(result.stderr)
    assert tree(tmp_path) == before


def test_largest_reliable_impulse_stops_at_the_first_impulse_below_the_target():
    rows = [{"impulse": i, "rate": r} for i, r in [(30.0, 1.0), (40.0, 0.9), (50.0, 0.4), (60.0, 1.0)]]
    assert largest_reliable_impulse(rows, 0.9) == 40.0  # 60 survived again, but 50 did not
    assert largest_reliable_impulse([{"impulse": 30.0, "rate": 0.2}], 0.9) is None


# seed -> model -> impulse -> pushes survived (of 5)
PUSHES = {0: {"gp": {30.0: 5, 40.0: 5}, "nominal": {30.0: 2, 40.0: 0}},
          1: {"gp": {30.0: 5, 40.0: 3}, "nominal": {30.0: 5, 40.0: 1}},
          3: {"gp": {30.0: 5, 40.0: 5}, "nominal": {30.0: 1, 40.0: 0}}}


def test_the_push_margin_counts_the_seeds_that_survive_every_push(tmp_path):
    pend = _sweep(tmp_path / "pendulum")
    pushes = tmp_path / "pushes"
    for seed, models in PUSHES.items():
        rows = [{"impulse": i, "model": m, "pushes": 5, "pushes_survived": k, "fell": k < 5,
                 "stop_reason": "fell" if k < 5 else "ran full duration"}
                for m, by_impulse in models.items() for i, k in by_impulse.items()]
        PushSweep(rows, {"models": list(models)}).write(
            Catalog(pushes / f"seed_{seed}", tmp_path, "segway_hw").push_sweep(), config={})
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={pend}",
                      f"ablations.push_sweep={pushes}", f"paths.reports={reports}", "ablations.success_target=0.6",
                      "ablations.pendulum_designs=null")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    m = metrics["segway_hw_push_margin"]
    assert m["impulses"] == [30.0, 40.0] and m["seeds"] == [0, 1, 3]
    assert [(r["impulse"], r["successes"], r["trials"]) for r in m["curves"]["gp"]] == [(30.0, 3, 3), (40.0, 2, 3)]
    assert [r["successes"] for r in m["curves"]["nominal"]] == [1, 0]
    assert m["largest_reliable_impulse"] == {"gp": 40.0, "nominal": None}  # 2/3 >= 0.6 at 40
    assert metrics["where_gp_helps"]["segway_hw_push_margin"]["score"] == {"gp": 40.0, "nominal": 0.0}
    assert (reports / "ablations" / "segway_hw_push_margin.png").stat().st_size > 10_000
    md = (reports / "ablations" / "report.md").read_text()
    assert "| 40 | 2/3 (" in md and "## segway_hw: the push margin over seeds" in md
    flat = metrics["curves"]["push_survival"]  # the flat records downstream scripts read
    assert {"controller": "gp", "impulse": 40.0, "seeds": 3, "survival": pytest.approx(2 / 3),
            "ci95": pytest.approx(list(wilson_interval(2, 3)))} in flat
    assert len(flat) == 4 and {r["controller"] for r in flat} == {"gp", "nominal"}
    tight = metrics["where_gp_helps"]["segway_hw_push_margin"]
    assert "gp_tight_vs_gp" not in tight  # no gp_tight in this sweep


def test_the_uncertainty_aware_mpc_is_compared_with_gp_on_the_push_margin(tmp_path):
    """gp_tight beside gp in the push sweep: its column, and 'hurts' when its margin is smaller."""
    pend = _sweep(tmp_path / "pendulum")
    pushes = tmp_path / "pushes"
    for seed in (0, 1):
        rows = [{"impulse": i, "model": m, "pushes": 5, "pushes_survived": k, "fell": k < 5, "stop_reason": "x"}
                for m, by in {"gp": {30.0: 5, 40.0: 5}, "gp_tight": {30.0: 5, 40.0: 2}}.items() for i, k in by.items()]
        PushSweep(rows, {}).write(Catalog(pushes / f"seed_{seed}", tmp_path, "segway_hw").push_sweep(), config={})
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={pend}",
                      f"ablations.push_sweep={pushes}", f"paths.reports={reports}", "ablations.pendulum_designs=null")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    row = metrics["where_gp_helps"]["segway_hw_push_margin"]
    assert row["score"] == {"gp": 40.0, "gp_tight": 30.0} and row["gp_tight_vs_gp"] == "hurts"
    md = (reports / "ablations" / "report.md").read_text()
    assert "**Uncertainty-aware MPC (each `<m>_tight` against `<m>`, the same fit):**" in md
    assert "`gp_tight` hurts." in md


# A space-filling design's sweep: gp swings up at n = 6 on every seed (uniform: 1 of 3).
SOBOL = {**OUTCOMES, (6, 0): {"gp": 2.0, "affine": None}, (6, 2): {"gp": 2.2, "affine": 2.9}}


def test_each_sampling_design_gets_its_curve_and_smallest_reliable_n(tmp_path):
    uniform = _sweep(tmp_path / "uniform")
    designs = tmp_path / "designs"
    _sweep(designs / "sobol", SOBOL)
    (designs / ".hydra").mkdir()  # the multirun's own folder is not a design
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={uniform}",
                      f"ablations.pendulum_designs={designs}", f"paths.reports={reports}",
                      "ablations.success_target=0.9", "ablations.push_sweep=null")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    by = metrics["pendulum_swingup_by_design"]
    assert set(by) == {"uniform", "sobol"}
    assert [(r["n"], r["successes"]) for r in by["sobol"]["curves"]["gp"]] == [(6, 3), (20, 3)]
    assert [(r["n"], r["successes"]) for r in by["uniform"]["curves"]["gp"]] == [(6, 1), (20, 3)]
    assert metrics["min_count_90"]["pendulum"] == {"uniform": {"gp": 20, "affine": None},
                                                   "sobol": {"gp": 6, "affine": None}}
    flat = metrics["curves"]["pendulum_swingup"]
    assert {(r["design"], r["model"], r["count"]) for r in flat} == {
        (d, m, n) for d in ("uniform", "sobol") for m in ("gp", "affine") for n in (6, 20)}
    sobol_gp6 = next(r for r in flat if (r["design"], r["model"], r["count"]) == ("sobol", "gp", 6))
    assert sobol_gp6["success_rate"] == 1.0 and sobol_gp6["seeds"] == 3
    assert sobol_gp6["median_time_s"] == pytest.approx(2.2)
    csv = (reports / "ablations" / "pendulum_designs.csv").read_text().splitlines()
    assert csv[0] == "n,gp_uniform,affine_uniform,gp_sobol,affine_sobol"
    assert [float(v) for v in csv[1].split(",")] == pytest.approx([6, 1 / 3, 0, 1, 1 / 3])
    md = (reports / "ablations" / "report.md").read_text()
    assert "## Pendulum swing-up by sampling design" in md and "| sobol | 6 | 3/3 (" in md
    assert (reports / "ablations" / "pendulum_designs.png").stat().st_size > 10_000


def test_the_push_section_is_any_systems(tmp_path):
    """ablations.push_system names the robot whose sweep it is: its catalog layout, keys and files."""
    pend = _sweep(tmp_path / "pendulum")
    pushes = tmp_path / "pushes"
    rows = [{"impulse": 5.0, "model": "gp", "pushes": 3, "pushes_survived": 3, "fell": False, "stop_reason": "x"}]
    PushSweep(rows, {}).write(Catalog(pushes / "seed_0", tmp_path, "mybot").push_sweep(), config={})
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", "ablations.segway_curve=null", f"ablations.pendulum_curve={pend}",
                      f"ablations.push_sweep={pushes}", "ablations.push_system=mybot", f"paths.reports={reports}",
                      "ablations.pendulum_designs=null")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    assert metrics["mybot_push_margin"]["largest_reliable_impulse"] == {"gp": 5.0}
    assert "mybot_push_margin" in metrics["where_gp_helps"]
    assert (reports / "ablations" / "mybot_push_margin.csv").exists()
    assert "## mybot: the push margin over seeds" in (reports / "ablations" / "report.md").read_text()


def _goal_rollout(success: bool) -> Rollout:
    roll = _rollout(success, None)
    roll.fell = not success
    return roll


# (K, seed) -> model -> time to the last goal (None: failed)
SEGWAY = {(8, 0): {"gp": None, "affine": 20.0}, (8, 1): {"gp": None, "affine": 21.0},
          (20, 0): {"gp": 19.0, "affine": 20.5}, (20, 1): {"gp": 19.5, "affine": None}}


def test_the_segway_curve_counts_successes_per_k_over_seeds(tmp_path):
    pend = _sweep(tmp_path / "pendulum")
    curve = tmp_path / "segway_curve"
    (curve / "collect" / "seed_0").mkdir(parents=True)  # the shared data folder is not a K
    for (k, seed), models in SEGWAY.items():
        job = Catalog(curve / f"k_{k}" / f"seed_{seed}", curve, "segway_sim")
        for model, t in models.items():
            _goal_rollout(t is not None).write(job.rollout(model), config={}, meta={
                "success": t is not None, "goals_total": 5, "goals_reached": 5 if t else 2,
                "duration_s": 60.0, "time_to_last_goal_s": t})  # (a run that holds its last goal to the end)
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", f"ablations.pendulum_curve={pend}",
                      f"ablations.segway_curve={curve}", "ablations.push_sweep=null", "ablations.pendulum_designs=null",
                      "ablations.segway_excitation=null", "ablations.segway_selection=null",
                      f"paths.reports={reports}", "ablations.success_target=0.5")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    m = metrics["segway_goals_vs_k"]
    assert m["grid_K"] == [8, 20] and m["seeds"] == [0, 1]
    assert [(r["K"], r["successes"]) for r in m["curves"]["gp"]] == [(8, 0), (20, 2)]
    assert m["curves"]["gp"][1]["median_time_s"] == pytest.approx(19.25)
    assert m["smallest_reliable_K"] == {"gp": 20, "affine": 8}  # affine: 2/2 at 8, 1/2 at 20 (≥ 0.5)
    assert metrics["min_count_50"]["segway_sim"] == {"nominal_mpc_drive": {"gp": 20, "affine": 8}}
    flat = metrics["curves"]["segway_goals"]
    assert {"design": "nominal_mpc_drive", "model": "affine", "count": 8, "seeds": 2, "success_rate": 1.0,
            "ci95": pytest.approx(list(wilson_interval(2, 2))), "median_time_s": 20.5} in flat
    assert metrics["where_gp_helps"]["segway_sim_smallest_k"]["verdict"] == "a line already does this"
    csv = (reports / "ablations" / "segway_goal_curve.csv").read_text().splitlines()
    assert csv[0] == "K,gp,affine" and csv[1] == "8,0.0,1.0"
    md = (reports / "ablations" / "report.md").read_text()
    assert "## segway_sim: the goal task against the number of training points" in md
    assert "| 20 | 2/2 (" in md


def _segway_curve(root, outcomes: dict, exploration_std, correlation_s):
    """A goal curve's folders: each (K, seed)'s rollouts and seed 0's collected data, whose meta
    names its exploration."""
    from pipeline.records import Transitions

    collect = Catalog(root / "collect" / "seed_0", root, "segway_sim")
    x = np.zeros((3, 7))
    Transitions(x, np.zeros((3, 2)), x, np.arange(3), {
        "state_names": ["X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot"], "input_names": ["u_left", "u_right"],
        "angle_states": ["theta", "psi"], "period": 0.05, "exploration_std": exploration_std,
        "exploration_correlation_s": correlation_s}).write(collect.transitions("goals"), config={})
    for (k, seed), models in outcomes.items():
        job = Catalog(root / f"k_{k}" / f"seed_{seed}", root, "segway_sim")
        for model, t in models.items():
            _goal_rollout(t is not None).write(job.rollout(model), config={}, meta={
                "success": t is not None, "goals_total": 5, "goals_reached": 5 if t else 2,
                "duration_s": 60.0, "time_to_last_goal_s": t})
    return root


def test_the_excitation_curve_is_set_beside_the_white_one_at_the_ks_it_ran(tmp_path):
    """+experiment=segway_excitation_curve's folders beside the goal curve's: both at the designed
    curve's K (8 only here), their smallest reliable K on that grid, the exploration each used read
    from its data, and the correlated rows in curves.segway_goals."""
    pend = _sweep(tmp_path / "pendulum")
    white = _segway_curve(tmp_path / "segway_curve", SEGWAY, [0.3, 0.3], None)
    designed = _segway_curve(tmp_path / "segway_excitation", {(8, 0): {"gp": 18.0, "affine": 20.0},
                                                               (8, 1): {"gp": None, "affine": 20.0}}, [0.2, 0.2], 0.1)
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", f"ablations.pendulum_curve={pend}",
                      f"ablations.segway_curve={white}", f"ablations.segway_excitation={designed}",
                      "ablations.segway_selection=null", "ablations.push_sweep=null", "ablations.pendulum_designs=null",
                      f"paths.reports={reports}", "ablations.success_target=0.5")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    by = metrics["segway_goals_by_excitation"]
    assert [r["K"] for r in by["white"]["curves"]["gp"]] == [8]  # the white curve cut to the designed grid
    assert by["white"]["smallest_reliable_K"] == {"gp": None, "affine": 8}
    assert by["correlated"]["smallest_reliable_K"] == {"gp": 8, "affine": 8}  # gp 1/2 at 8 reaches 0.5
    assert by["correlated"]["grid_K"] == [8] and by["correlated"]["exploration"] == {
        "exploration_std": [0.2, 0.2], "exploration_correlation_s": 0.1}
    assert set(metrics["min_count_50"]["segway_sim"]) == {"nominal_mpc_drive"}  # a count on another grid is not set beside it
    rows = [r for r in metrics["curves"]["segway_goals"] if r["design"] == "nominal_mpc_drive_correlated"]
    assert {(r["model"], r["count"], r["success_rate"]) for r in rows} == {("gp", 8, 0.5), ("affine", 8, 1.0)}
    md = (reports / "ablations" / "report.md").read_text()
    assert "white Gaussian noise of std [0.3, 0.3] per step" in md
    assert "AR(1) of std [0.2, 0.2] and correlation time 0.1 s" in md
    assert "| K | gp: white σ 0.3 / AR(1) σ 0.2, τ 0.1 s |" in md
    assert "| 8 | 0/2 (0.00–0.66) / 1/2 (" in md
    assert (reports / "ablations" / "segway_excitation.png").is_file()
    csv = (reports / "ablations" / "segway_excitation.csv").read_text().splitlines()
    assert csv[0] == "K,gp_white,affine_white,gp_correlated,affine_correlated" and csv[1] == "8,0.0,1.0,0.5,1.0"


def test_the_selection_curve_is_set_beside_the_clustered_one_at_the_ks_it_ran(tmp_path):
    """+experiment=segway_selection_curve's folders (the K rows chosen by variance) beside the goal
    curve's: both at the selection's K, the pilot's size read from a job's training set, the
    variance rows in curves.segway_goals, figure and CSV."""
    from pipeline.records import Transitions

    pend = _sweep(tmp_path / "pendulum")
    clustered = _segway_curve(tmp_path / "segway_curve", SEGWAY, [0.3, 0.3], None)
    chosen = _segway_curve(tmp_path / "segway_selection", {(8, 0): {"gp": 18.0, "affine": 20.0},
                                                            (8, 1): {"gp": 19.0, "affine": None}}, [0.3, 0.3], None)
    x = np.zeros((8, 7))
    Transitions(x, np.zeros((8, 2)), x, np.arange(8), {
        "state_names": ["X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot"], "input_names": ["u_left", "u_right"],
        "angle_states": ["theta", "psi"], "period": 0.05, "cluster": "variance", "variance_pilot": 40}).write(
        Catalog(chosen / "k_8" / "seed_0", chosen, "segway_sim").clustered("goals"), config={})
    reports = tmp_path / "reports"
    result = run_main("stage=ablations", "system=pendulum", f"ablations.pendulum_curve={pend}",
                      f"ablations.segway_curve={clustered}", "ablations.segway_excitation=null",
                      f"ablations.segway_selection={chosen}", "ablations.push_sweep=null",
                      "ablations.pendulum_designs=null", f"paths.reports={reports}", "ablations.success_target=0.9")
    assert result.code == 0, result
    metrics = json.loads((reports / "ablations" / "metrics.json").read_text())
    by = metrics["segway_goals_by_selection"]
    assert [r["K"] for r in by["clustered"]["curves"]["gp"]] == [8]
    assert by["clustered"]["smallest_reliable_K"] == {"gp": None, "affine": 8}
    assert by["variance"]["smallest_reliable_K"] == {"gp": 8, "affine": None}
    rows = [r for r in metrics["curves"]["segway_goals"] if r["design"] == "nominal_mpc_drive_variance_rows"]
    assert {(r["model"], r["count"], r["success_rate"]) for r in rows} == {("gp", 8, 1.0), ("affine", 8, 0.5)}
    md = (reports / "ablations" / "report.md").read_text()
    assert "## segway_sim: the training rows chosen by the GP's variance" in md
    assert "fits a pilot GP on the 40 rows" in md and "| K | gp: clustered / by variance |" in md
    assert "| 8 | 0/2 (0.00–0.66) / 2/2 (" in md
    csv = (reports / "ablations" / "segway_selection.csv").read_text().splitlines()
    assert csv[0] == "K,gp_clustered,affine_clustered,gp_variance,affine_variance" and csv[1] == "8,0.0,1.0,1.0,0.5"
    assert (reports / "ablations" / "segway_selection.png").is_file()


def test_the_segway_reports_k_sweep_reads_this_seeds_jobs_of_a_curve(tmp_path):
    """report_segway's K sweep takes k_<K>/ jobs (one run each) or, from a curve over seeds,
    k_<K>/seed_<seed>/ for the config's seed; K is the clustered set's size."""
    from conftest import compose_config

    from pipeline.records import Transitions
    from stages.report_segway import _points_sweep

    def job(root, k, models):
        cat = Catalog(root, tmp_path, "segway_sim")
        Transitions(np.zeros((k, 7)), np.zeros((k, 2)), np.zeros((k, 7)), np.arange(k)).write(
            cat.clustered("goals"), config={})
        for model, ok in models.items():
            _goal_rollout(ok).write(cat.rollout(model), config={},
                                    meta={"success": ok, "goals_reached": 5 if ok else 1})

    curve, plain = tmp_path / "curve", tmp_path / "plain"
    job(curve / "k_8" / "seed_0", 8, {"gp": False, "gp_tight": False})
    job(curve / "k_8" / "seed_1", 8, {"gp": True})
    job(curve / "k_20" / "seed_1", 20, {"gp": True})  # no seed-0 job at K = 20: left out
    job(plain / "k_12", 12, {"affine": True})
    with compose_config(["system=segway_sim", f"paths.data={tmp_path}"]) as cfg:
        rows = _points_sweep(cfg, curve, [])
        assert [(r["n_train"], r["model"], r["success"]) for r in rows] == [(8, "gp", False), (8, "gp_tight", False)]
        assert [(r["n_train"], r["model"]) for r in _points_sweep(cfg, plain, [])] == [(12, "affine")]
