"""The offline part of a report: open-loop prediction errors on held-out logs (stage=offline).

``section(cfg, out_dir, dpi)`` reads each scored dataset's PredictionErrors record and returns
its metrics and markdown: per dataset a table (rows: model × horizon, columns: the states and
their mean, normalised RMS; the best model per horizon and column in bold) and the figure
``offline_<dataset>.png`` (the mean over states against the horizon, one line per model).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.figures.common import save
from pipeline.figures.offline import error_vs_horizon_figure
from pipeline.records import PredictionErrors
from stages import factories
from stages.offline import scored_datasets
from stages.report_common import NOT_IN_PAPER, figure_lines, fmt, outcome_list
from stages.report_models import TaskRow


def _number(v: float) -> float | None:
    """A JSON-able metric: None for NaN or inf (metrics.json holds no NaN)."""
    return float(v) if math.isfinite(v) else None


def _mean(values) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def tables(record: PredictionErrors) -> tuple[list[str], list[int], list[str], dict]:
    """Models, horizons, states (in the record's order) and {(model, H): {state: normalised RMS}}."""
    rows = record.rows
    models = list(dict.fromkeys(r["model"] for r in rows))
    horizons = list(dict.fromkeys(r["horizon"] for r in rows))
    states = list(dict.fromkeys(r["state"] for r in rows))
    cells = {}
    for r in rows:
        cells.setdefault((r["model"], r["horizon"]), {})[r["state"]] = r["normalised_rmse"]
    return models, horizons, states, cells


def _table(models, horizons, states, cells, means) -> list[str]:
    lines = ["| model | H | " + " | ".join(states) + " | mean |", "|---|---|" + "---|" * (len(states) + 1)]
    for h in horizons:
        columns = {s: {m: cells[m, h][s] for m in models} for s in states}
        columns["mean"] = {m: means[m, h] for m in models}
        best = {c: min((v for v in by_m.values() if math.isfinite(v)), default=None) for c, by_m in columns.items()}
        for m in models:
            text = []
            for c in [*states, "mean"]:
                v = columns[c][m]
                cell = fmt(v) if math.isfinite(v) else "—"
                text.append(f"**{cell}**" if best[c] is not None and v == best[c] and len(models) > 1 else cell)
            lines.append(f"| {m} | {h} | " + " | ".join(text) + " |")
    return lines


def section(cfg, out_dir: Path, dpi: int) -> tuple[dict, list[str]]:
    """Metrics ``{dataset: {...}}`` and the markdown lines of the offline evaluation."""
    catalog, coords = factories.catalog(cfg), factories.coordinates(cfg)
    owner = f"system '{cfg.system.name}'"
    records = {name: PredictionErrors.read(catalog.prediction_errors(name), coords, owner)
               for name in scored_datasets(cfg)}
    first = next(iter(records.values())).meta
    logs = ", ".join(f"`{f}`" for f in first["logs"])
    lines = ["## Offline prediction errors (held-out logs)", "",
             f"Held-out logs {logs}, read like the training logs and never seen by any fit. Each model "
             "is rolled out H steps open loop from the logged state with the logged inputs, from every start "
             "whose H steps lie in one segment; per state, the RMS error at step H divided by the std of that "
             "state's logged H-step change x_{k+H} − x_k over the same starts (angles wrapped): 1 is the error of "
             "predicting every start's change by the mean change. Models: as in *Where the GP helps*. "
             "Bold: the best model per horizon and column.", ""]
    metrics = {}
    for name, record in records.items():
        models, horizons, states, cells = tables(record)
        means = {(m, h): _mean(cells[m, h].values()) for m in models for h in horizons}
        n = {h: next(r["n"] for r in record.rows if r["horizon"] == h) for h in horizons}
        figure = f"offline_{name}.png"
        save(error_vs_horizon_figure({m: {h: means[m, h] for h in horizons} for m in models},
                                     f"{name}: open-loop error on held-out logs"), Path(out_dir) / figure, dpi)
        metrics[name] = {
            "n_train": record.meta["n_train"], "n_transitions": record.meta["n_transitions"],
            "windows": {f"H{h}": n[h] for h in horizons},
            "mean_normalised_rmse": {m: {f"H{h}": _number(means[m, h]) for h in horizons} for m in models},
            "normalised_rmse": {m: {f"H{h}": {s: _number(cells[m, h][s]) for s in states} for h in horizons}
                                for m in models}}
        meta = record.meta
        lines += [f"### {name} ({meta['n_train']} training points)", "",
                  f"{meta['n_transitions']} held-out transitions of {meta['period']} s in {meta['segments']} "
                  "segment(s); starts per horizon: " + ", ".join(f"H = {h}: {n[h]}" for h in horizons) + ".", "",
                  *_table(models, horizons, states, cells, means), "",
                  *figure_lines([(figure, f"offline {name}")], NOT_IN_PAPER,
                                "the mean normalised open-loop RMS error of each model against the prediction "
                                "horizon H on the held-out logs, " + outcome_list(
                                    {m: f"{fmt(_number(means[m, max(horizons)]))} at H = {max(horizons)}"
                                     for m in models}))]
    return metrics, lines


def comparison_rows(metrics: dict) -> list[TaskRow]:
    """Per scored dataset, the shortest and the longest horizon's mean normalised RMS (lower is better)."""
    rows = []
    for name, m in metrics.items():
        errors = m["mean_normalised_rmse"]
        horizons = list(next(iter(errors.values())))
        for h in dict.fromkeys([horizons[0], horizons[-1]]):
            score = {model: by_h[h] for model, by_h in errors.items()}
            rows.append(TaskRow(f"offline_{name}_{h}", f"held-out log, {name} model: normalised RMS at H = {h[1:]} open-loop steps",
                                cells={model: fmt(v) for model, v in score.items()}, score=score, better="lower",
                                runs="one held-out log"))
    return rows
