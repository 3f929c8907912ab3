"""Figures of the sweeps over seeds (reports/ablations/): success rate against data count."""

from __future__ import annotations


import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from pipeline.figures.common import draw_order, model_style


def _nudges(names: list[str], grid: np.ndarray) -> dict[str, float]:
    """An additive x offset per series, centred on 0, so the error bars at one grid value stand apart."""
    step = 0.008 * (np.ptp(grid) if len(grid) > 1 and np.ptp(grid) > 0 else max(abs(float(grid[0])), 1.0))
    return {name: (k - (len(names) - 1) / 2) * step for k, name in enumerate(names)}


def success_curve_figure(curves: dict[str, list[dict]], target: float, x_label: str, title: str,
                         x_key: str = "n", legend_title: str = "MPC model",
                         time_label: str = "median time to upright [s]",
                         styles: dict[str, dict] | None = None) -> Figure:
    """Left: each model's success rate against ``x_key`` (a data count n, an impulse) with its
    95 % Wilson interval (``curves[model]`` rows: x_key, rate, wilson_95, and median_time_s where
    a success has a time), the target rate dashed, the bars of one x a little apart; right, where
    the rows carry times: the median time to success among the seeds that succeeded, the marker's
    area growing with their number. ``styles``: line styles of series that are not model names."""
    timed = any("median_time_s" in r for rows in curves.values() for r in rows)
    fig, axes = plt.subplots(1, 2 if timed else 1, figsize=(11.5 if timed else 7.2, 3.6), squeeze=False)
    rate_ax, time_ax = axes[0, 0], (axes[0, 1] if timed else None)
    grid = np.array(sorted({r[x_key] for rows in curves.values() for r in rows}), dtype=np.float64)
    nudge = _nudges(list(curves), grid)
    for model in draw_order(curves):
        rows = curves[model]
        x = np.array([r[x_key] for r in rows], dtype=np.float64)
        rate = np.array([r["rate"] for r in rows])
        lo, hi = (np.array([r["wilson_95"][i] for r in rows]) for i in (0, 1))
        style = {**model_style(model), **(styles or {}).get(model, {})}
        style.setdefault("marker", "o")
        yerr = np.maximum(0.0, [rate - lo, hi - rate])  # the interval holds the rate (up to rounding)
        rate_ax.errorbar(x + nudge[model], rate, yerr=yerr, ms=4, capsize=3, label=model, **style)
        if timed:
            times = np.array([np.nan if r.get("median_time_s") is None else r["median_time_s"] for r in rows])
            if np.isfinite(times).any():
                line = {k: v for k, v in style.items() if k != "marker"}
                time_ax.plot(x, times, **line)
                time_ax.scatter(x, times, s=[6 + 60 * r["successes"] / max(r["trials"], 1) for r in rows],
                                color=line.get("color"), marker=style["marker"], zorder=3)
    rate_ax.axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:.0%}")
    rate_ax.set(xlabel=x_label, ylabel="success rate over seeds", ylim=(-0.05, 1.05), title=title)
    rate_ax.set_xticks(grid)
    handles, labels = rate_ax.get_legend_handles_labels()
    order = [labels.index(m) for m in curves] + [labels.index(f"target {target:.0%}")]
    fig.legend([handles[i] for i in order], [labels[i] for i in order], title=legend_title, loc="outside right center")
    if timed:
        time_ax.set(xlabel=x_label, ylabel=time_label,
                    title="Among the seeds that succeeded\n(marker area: how many)")
        time_ax.set_xticks(grid)
    return fig
