"""Where the GP helps: every report's side-by-side of the GP, the affine-mean GP, the affine
least-squares line and the analytic model on the same data, with a verdict per task.

A task row holds, per model, either a success (goal reached, swing-up held, all pushes survived)
or a score (an error: lower is better; a push margin: higher is better). The verdict says which
learned model the result needs:

- ``a line already does this``: the affine least-squares model succeeds (or no GP scores more
  than ``MARGIN`` better than it);
- ``needs the GP``: some GP succeeds where the line does not (or scores more than ``MARGIN``
  better: an error below (1 − MARGIN) × the line's, a margin above (1 + MARGIN) × the line's);
- ``no learned model does this``: none of them succeeds.

The analytic model (``true`` / ``nominal``), the GP of its residual (``gp_residual``, which
rests on that model as well as on the data) and the sparse GP (``gp_sparse``, fitted on every
collected transition, not only the training points) are shown for reference and never enter a
verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pipeline.config import DATA_ONLY_MODELS, GP_MODEL_NAMES, TIGHT_SUFFIX, tightened_base
from stages.report_common import fmt

LEARNED = DATA_ONLY_MODELS  # the models a verdict compares (gp_residual also rests on the analytic model)
LINE = "affine"
GPS = ("gp", "gp_affine", "gp_select")
# what a sweep's jobs may have run: the learned models and their GPs' uncertainty-aware MPCs
SWEPT = (*LEARNED, *(f"{m}{TIGHT_SUFFIX}" for m in LEARNED if m in GP_MODEL_NAMES))

MARGIN = 0.1  # a GP's score must beat the line's by this fraction to count as better

VERDICT_LINE = "a line already does this"
VERDICT_GP = "needs the GP"
VERDICT_NONE = "no learned model does this"


def _affine_mean_gp_legend(m) -> str:
    """gp_affine's bullet: its prior mean (``model.gp_affine_mean``) and lengthscale band."""
    lo, hi = (float(v) for v in m.lengthscale_bounds[str(m.gp_affine_mean)] or (0.0, math.inf))
    band = (f"every lengthscale in [{fmt(lo)}, {fmt(hi)}] × its input's training std" if math.isfinite(hi) and lo > 0
            else f"every lengthscale ≥ {fmt(lo)} × its input's training std" if lo > 0 else "unbounded lengthscales")
    if str(m.gp_affine_mean) == "least_squares":
        mean = ("the affine baseline's line held fixed as its prior mean (by ridge least squares, λ = "
                f"{m.affine_ridge:g}; an angle the data wrap around by its first harmonic) and its kernel fitted "
                "on the line's residuals")
    else:
        mean = "an affine prior mean (affine in the non-angle inputs, first harmonic in the angles, weights integrated out)"
    return f"`gp_affine`: the same GP with {mean}, and {band} (`model.affine_mean_gp`, `model.gp_affine_mean`)"


def model_legend(cfg, models) -> list[str]:
    """Markdown bullets naming each model of ``models`` as fitted by this configuration."""
    m = cfg.model
    text = {
        "gp": f"`gp`: the paper's GP (prior mean {m.mean}, one exact GP per learned state)",
        "gp_affine": _affine_mean_gp_legend(m),
        "gp_select": "`gp_select`: `gp` or `gp_affine`, whichever has the lower one-step error on the collected "
                     "transitions the clustering left out (`model.gp_select`; with fewer than "
                     f"{m.select_min_left_out} of them, "
                     + ("the lower closed-form leave-one-out error on the training points" if m.select_loo
                        else f"`{m.select_fallback}`")
                     + "): its closed loops are the chosen model's own",
        "affine": f"`affine`: Δx ≈ W s + b by ridge least squares (λ = {m.affine_ridge:g}) on the GP's training "
                  "points, in its layout",
        "gp_sparse": "`gp_sparse`: a sparse GP (constant mean) conditioned on every collected transition, with "
                     "the rows the clustering kept as its inducing points and `gp`'s hyperparameters as its start "
                     f"(`model.sparse_hypers = {m.sparse_hypers}`; the dataset's `sparse_gp`; not in a verdict: "
                     "it has seen more rows than the others)",
        "gp_residual": f"`gp_residual`: the nominal analytic model plus a GP (prior mean {m.residual_mean}) of its "
                       "residual x_{t+T} − F(x_t, u_t) on the same points (`system.residual_gp`; not in a verdict: "
                       "it rests on the analytic model too)",
        "true": "`true`: the analytic model the plant simulates (a reference, not learned)",
        "nominal": "`nominal`: the analytic reference model (not learned; the plant differs from it)",
    }
    for name in models:
        if tightened_base(name) in text:
            text[name] = (f"`{name}`: `{tightened_base(name)}`'s own record under the uncertainty-aware "
                          "MPC: the soft state bounds of `mpc.tightened` (the settings of the system that ran it) "
                          "tightened at each step k of the plan by c σ_k, the GP's predictive std propagated along "
                          "the plan (zero-order robust GP-MPC; not in a verdict: the same fit under another "
                          "controller)")
    return [f"- {text[name]}" for name in dict.fromkeys(models) if name in text]


@dataclass
class TaskRow:
    """One task's outcome per model: ``key`` names it in the metrics (``headline.json``), ``task``
    in the table; ``cells`` is what the table shows; ``success`` (binary tasks) or ``score`` with
    ``better`` ("lower" | "higher") decides the verdict; ``runs`` says how many runs each cell
    rests on."""

    key: str
    task: str
    cells: dict[str, str]
    success: dict[str, bool] = field(default_factory=dict)
    score: dict[str, float | None] = field(default_factory=dict)
    better: str = "lower"
    runs: str = "one run (seed 0)"

    def decide(self) -> tuple[str, list[str], str]:
        """(verdict, the GPs that earn it, the numbers behind a scored one): the rules of the
        module docstring. The verdict and the GP names are what metrics.json keeps (no printed
        numbers: they would flip with the last digit on another machine)."""
        if self.success:
            line = self.success.get(LINE)
            gps = [g for g in GPS if self.success.get(g)]
            if line:
                return VERDICT_LINE, [], ""
            if gps:
                return VERDICT_GP, gps, ""
            return VERDICT_NONE, [], ""
        scores = {k: v for k, v in self.score.items() if k in LEARNED and v is not None and not math.isnan(v)}
        if LINE not in scores or not any(g in scores for g in GPS):
            return "—", [], ""
        sign = 1.0 if self.better == "lower" else -1.0
        best_gp = min((g for g in GPS if g in scores), key=lambda g: sign * scores[g])
        bar = scores[LINE] * (1.0 - sign * MARGIN)
        if sign * scores[best_gp] < sign * bar:
            return VERDICT_GP, [best_gp], f"{best_gp} {fmt(scores[best_gp])} vs line {fmt(scores[LINE])}"
        return VERDICT_LINE, [], ""

    def verdict(self) -> str:
        """The table's verdict: the rule's name, with the GPs (or the numbers) that earn it."""
        verdict, gps, numbers = self.decide()
        if numbers:
            return f"{verdict} ({numbers})"
        if gps and self.success.get(LINE) is not None:
            return f"{verdict} ({', '.join(gps)})"
        return verdict

    def tightened_effects(self) -> dict[str, str]:
        """Each ``<m>_tight`` against ``<m>`` (the same fit, another controller): "helps", "hurts"
        or "no difference" on this row's success or score (no margin), where both ran."""
        values = self.success if self.success else self.score
        out = {}
        for tight, a in values.items():
            b = values.get(tightened_base(tight))  # None unless tight is a <gp model>_tight that ran beside it
            if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in (a, b)):
                continue
            better = (a > b) if (self.success or self.better == "higher") else (a < b)
            out[tight] = "no difference" if a == b else ("helps" if better else "hurts")
        return out

    def values(self) -> dict:
        """Per model, the success flag or the score (a headline metric; inf: no failure in range)."""
        return dict(self.success) if self.success else {k: v for k, v in self.score.items() if v is not None}

    def metrics(self) -> dict:
        verdict, gps, _ = self.decide()
        out = {"task": self.task, "verdict": verdict, "earned_by": gps, "runs": self.runs}
        for tight, effect in self.tightened_effects().items():
            out[f"{tight}_vs_{tightened_base(tight)}"] = effect
        if self.success:
            out["success"] = dict(self.success)
        else:
            out.update(score={k: v for k, v in self.score.items()}, better=self.better)
        return out


def comparison_section(rows: list[TaskRow], models, cfg) -> tuple[dict, list[str]]:
    """The ``## Where the GP helps`` section: a table (rows: tasks; columns: models, verdict, runs),
    the legend and the two lists (what needs the GP, what a line already does); and its metrics
    ``{task key: {task, verdict, earned_by, success | score, runs}}``."""
    models = list(dict.fromkeys(models))
    lines = ["## Where the GP helps", "",
             "Every model below is fitted on the same training points (or is the analytic reference"
             + ("; `gp_sparse` on every collected transition, through those points" if "gp_sparse" in models else "")
             + "). "
             "Verdict: whether the learned result needs a GP or a line fitted to the same data already gives it "
             f"(the analytic model is not counted; on a score, a GP counts as better only when it beats the line by "
             f"more than {MARGIN:.0%}).", "",
             "| task | " + " | ".join(models) + " | verdict | evidence |", "|---|" + "---|" * (len(models) + 2)]
    for row in rows:
        cells = [row.cells.get(m, "—") for m in models]
        lines.append(f"| {row.task} | " + " | ".join(cells) + f" | {row.verdict()} | {row.runs} |")
    need = [r.task for r in rows if r.verdict().startswith(VERDICT_GP)]
    line = [r.task for r in rows if r.verdict() == VERDICT_LINE]
    none = "nothing measured here"
    lines += ["", *model_legend(cfg, models), "",
              f"**Needs the GP:** {'; '.join(need) if need else none}. "
              f"**A line fitted to the same data already gives:** {'; '.join(line) if line else none}.", ""]
    effects = [(r.task, t, e) for r in rows for t, e in r.tightened_effects().items()]
    if effects:
        lines += ["**Uncertainty-aware MPC (each `<m>_tight` against `<m>`, the same fit):** "
                  + "; ".join(f"{task}: `{t}` {effect}" for task, t, effect in effects) + ".", ""]
    return {r.key: r.metrics() for r in rows}, lines


def headline(rows: list[TaskRow]) -> dict:
    """``{task key: {model: success or score}}``: the few numbers ``dvc metrics show`` lists
    (reports/<system>/headline.json; the detail stays in metrics.json). Infinite scores (no
    failure in the swept range) are written as null; scores are rounded to 4 significant digits."""
    def shown(v):
        if isinstance(v, bool) or not isinstance(v, float):
            return v
        return None if math.isinf(v) else float(f"{v:.4g}")

    return {r.key: {m: shown(v) for m, v in r.values().items()} for r in rows}


def success_cell(ok: bool | None, detail: str = "") -> str:
    """``yes`` / ``no`` with an optional detail in brackets; ``—`` when the model did not run."""
    if ok is None:
        return "—"
    return ("yes" if ok else "no") + (f" ({detail})" if detail else "")


def rate_cell(successes: int, runs: int) -> str:
    return f"{successes}/{runs}"
