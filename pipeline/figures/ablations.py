"""Figures of the sweeps over seeds (reports/ablations/): success rate against data count."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.common import model_style, save


def success_curve_figure(path: Path, curves: dict[str, list[dict]], target: float, x_label: str, title: str,
                         dpi: int, x_key: str = "n", legend_title: str = "MPC model",
                         time_label: str = "median time to upright [s]") -> None:
    """Left: each model's success rate against ``x_key`` (a data count n, an impulse) with its
    95 % Wilson interval (``curves[model]`` rows: x_key, rate, wilson_95, and median_time_s where
    a success has a time), the target rate dashed; right, where the rows carry times: the median
    time to success among the seeds that succeeded."""
    timed = any("median_time_s" in r for rows in curves.values() for r in rows)
    fig, axes = plt.subplots(1, 2 if timed else 1, figsize=(10 if timed else 6, 3.6), squeeze=False)
    rate_ax, time_ax = axes[0, 0], (axes[0, 1] if timed else None)
    for k, (model, rows) in enumerate(curves.items()):
        n = np.array([r[x_key] for r in rows], dtype=np.float64) * (1 + 0.015 * (k - 1))  # a nudge: bars apart
        rate = np.array([r["rate"] for r in rows])
        lo, hi = (np.array([r["wilson_95"][i] for r in rows]) for i in (0, 1))
        style = model_style(model)
        yerr = np.maximum(0.0, [rate - lo, hi - rate])  # the interval holds the rate (up to rounding)
        rate_ax.errorbar(n, rate, yerr=yerr, marker="o", ms=4, capsize=3, label=model, **style)
        if timed:
            times = [np.nan if r.get("median_time_s") is None else r["median_time_s"] for r in rows]
            time_ax.plot(n, times, marker="o", ms=4, label=model, **style)
    rate_ax.axhline(target, color="r", ls="--", lw=0.8, label=f"{target:.0%}")
    rate_ax.set(xlabel=x_label, ylabel="success rate over seeds", ylim=(-0.05, 1.05), title=title)
    rate_ax.legend(title=legend_title)
    if timed:
        time_ax.set(xlabel=x_label, ylabel=time_label, title="Among the seeds that succeeded")
        time_ax.legend(title=legend_title)
    save(fig, path, dpi)
