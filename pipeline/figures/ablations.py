"""Figures of the sweeps over seeds (reports/ablations/): success rate against data count."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.common import model_style, save


def success_curve_figure(path: Path, curves: dict[str, list[dict]], target: float, x_label: str, title: str,
                         dpi: int) -> None:
    """Left: each model's success rate against the data count with its 95 % Wilson interval
    (``curves[model]`` rows: n, rate, wilson_95, median_time_s), the target rate dashed; right:
    the median time to success among the seeds that succeeded."""
    fig, (rate_ax, time_ax) = plt.subplots(1, 2, figsize=(10, 3.6))
    for k, (model, rows) in enumerate(curves.items()):
        n = np.array([r["n"] for r in rows], dtype=np.float64) * (1 + 0.015 * (k - 1))  # a nudge: bars apart
        rate = np.array([r["rate"] for r in rows])
        lo, hi = (np.array([r["wilson_95"][i] for r in rows]) for i in (0, 1))
        style = model_style(model)
        yerr = np.maximum(0.0, [rate - lo, hi - rate])  # the interval holds the rate (up to rounding)
        rate_ax.errorbar(n, rate, yerr=yerr, marker="o", ms=4, capsize=3, label=model, **style)
        times = [np.nan if r["median_time_s"] is None else r["median_time_s"] for r in rows]
        time_ax.plot(n, times, marker="o", ms=4, label=model, **style)
    rate_ax.axhline(target, color="r", ls="--", lw=0.8, label=f"{target:.0%}")
    rate_ax.set(xlabel=x_label, ylabel="success rate over seeds", ylim=(-0.05, 1.05), title=title)
    time_ax.set(xlabel=x_label, ylabel="median time to upright [s]", title="Among the seeds that succeeded")
    rate_ax.legend(title="MPC model")
    time_ax.legend(title="MPC model")
    save(fig, path, dpi)
