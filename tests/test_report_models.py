"""Where the GP helps: the verdict rules and the section every report carries."""

from __future__ import annotations

import math

import pytest

from conftest import compose_config

from stages.report_models import VERDICT_GP, VERDICT_LINE, VERDICT_NONE, TaskRow, comparison_section, headline


def _binary(**success) -> TaskRow:
    return TaskRow("task", "task", cells={m: str(v) for m, v in success.items()}, success=success)


@pytest.mark.parametrize("success, verdict", [
    ({"gp": True, "gp_affine": True, "affine": True, "true": True}, VERDICT_LINE),
    ({"gp": False, "gp_affine": False, "affine": True, "nominal": True}, VERDICT_LINE),  # the line beats the GPs
    ({"gp": True, "gp_affine": False, "affine": False, "true": True}, f"{VERDICT_GP} (gp)"),
    ({"gp": False, "gp_affine": True, "affine": False}, f"{VERDICT_GP} (gp_affine)"),
    ({"gp": True, "gp_affine": True, "affine": False}, f"{VERDICT_GP} (gp, gp_affine)"),
    ({"gp": False, "gp_affine": False, "affine": False, "true": True}, VERDICT_NONE),  # the analytic model never counts
    ({"gp": True, "true": True}, VERDICT_GP),  # no line ran: nothing to compare it with
])
def test_binary_verdicts(success, verdict):
    assert _binary(**success).verdict() == verdict


def test_scored_verdicts_follow_the_direction():
    lower = TaskRow("error", "error", cells={}, score={"gp": 0.2, "gp_affine": 0.3, "affine": 0.25, "nominal": 0.01})
    assert lower.verdict() == f"{VERDICT_GP} (gp 0.2 vs line 0.25)"  # nominal's 0.01 is not a learned model
    lower.score["affine"] = 0.2
    assert lower.verdict() == VERDICT_LINE  # a tie goes to the line: the GP must be better to earn its place
    lower.score.update(gp=0.23, affine=0.25)
    assert lower.verdict() == VERDICT_LINE  # 8 % better is within the margin
    lower.score.update(gp=0.2249)
    assert lower.verdict() == f"{VERDICT_GP} (gp 0.225 vs line 0.25)"  # just past 10 %
    assert TaskRow("m", "m", cells={}, score={"gp": 38.0, "affine": 35.0}, better="higher").verdict() == VERDICT_LINE
    assert TaskRow("m", "m", cells={}, score={"gp": 38.6, "affine": 35.0}, better="higher").verdict().startswith(VERDICT_GP)
    higher = TaskRow("margin", "margin", cells={}, score={"gp": 45.0, "gp_affine": math.inf, "affine": 35.0}, better="higher")
    assert higher.verdict().startswith(f"{VERDICT_GP} (gp_affine inf")  # inf: lost no push in the sweep
    higher.score["affine"] = math.inf
    assert higher.verdict() == VERDICT_LINE
    assert TaskRow("x", "x", cells={}, score={"gp": 1.0, "affine": None}).verdict() == "—"  # the line did not run
    assert TaskRow("x", "x", cells={}, score={"affine": 1.0, "gp": math.nan}).verdict() == "—"


def test_the_section_tables_every_model_and_lists_each_task_once():
    rows = [_binary(gp=True, gp_affine=True, affine=False, true=True),
            _binary(gp=True, gp_affine=True, affine=True, true=True),
            TaskRow("held_out", "held-out error", cells={"gp": "0.1", "affine": "0.3"}, score={"gp": 0.1, "affine": 0.3},
                    runs="one log")]
    (rows[0].key, rows[0].task), (rows[1].key, rows[1].task) = ("swingup", "swing-up"), ("balance", "balance")
    with compose_config(["system=pendulum"]) as cfg:
        metrics, lines = comparison_section(rows, ["gp", "gp_affine", "affine", "true"], cfg)
    header = next(line for line in lines if line.startswith("| task |"))
    assert header == "| task | gp | gp_affine | affine | true | verdict | evidence |"
    table = [line for line in lines if line.startswith("| ") and not line.startswith("| task")]
    assert len(table) == 3 and table[2] == "| held-out error | 0.1 | — | 0.3 | — | needs the GP (gp 0.1 vs line 0.3) | one log |"
    summary = next(line for line in lines if line.startswith("**Needs the GP:**"))
    assert summary == ("**Needs the GP:** swing-up; held-out error. "
                       "**A line fitted to the same data already gives:** balance.")
    assert [line for line in lines if line.startswith("- `")][0].startswith("- `gp`: the paper's GP (prior mean constant")
    assert metrics["swingup"] == {"task": "swing-up", "verdict": "needs the GP", "earned_by": ["gp", "gp_affine"],
                                  "runs": "one run (seed 0)",
                                   "success": {"gp": True, "gp_affine": True, "affine": False, "true": True}}
    assert metrics["held_out"]["score"] == {"gp": 0.1, "affine": 0.3}
    assert (metrics["held_out"]["verdict"], metrics["held_out"]["earned_by"]) == ("needs the GP", ["gp"])  # no numbers
    assert metrics["balance"]["verdict"] == "a line already does this" and metrics["balance"]["earned_by"] == []
    assert headline(rows) == {"swingup": {"gp": True, "gp_affine": True, "affine": False, "true": True},
                              "balance": {"gp": True, "gp_affine": True, "affine": True, "true": True},
                              "held_out": {"gp": 0.1, "affine": 0.3}}
    rows[2].score["gp_affine"] = math.inf
    assert headline(rows)["held_out"]["gp_affine"] is None  # JSON has no inf


@pytest.mark.parametrize("overrides, mean, band", [
    ([], "an affine prior mean (affine in the non-angle inputs, first harmonic in the angles, weights integrated out)",
     "every lengthscale ≥ 0.1 × its input's training std"),
    (["model.gp_affine_mean=least_squares", "model.lengthscale_bounds.least_squares=[0.1,1.0]"],
     "the affine baseline's line held fixed as its prior mean", "every lengthscale in [0.1, 1] × its input's training std"),
    (["model.gp_affine_mean=least_squares", "model.lengthscale_bounds.least_squares=null"],
     "the affine baseline's line held fixed as its prior mean", "unbounded lengthscales"),
])
def test_the_legend_names_the_affine_mean_gps_mean_and_band_as_configured(overrides, mean, band):
    from stages.report_models import model_legend

    with compose_config(["system=pendulum", *overrides]) as cfg:
        bullet, = model_legend(cfg, ["gp_affine"])
    assert bullet.startswith(f"- `gp_affine`: the same GP with {mean}") and f", and {band} (" in bullet, bullet
