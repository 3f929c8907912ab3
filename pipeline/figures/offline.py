"""Offline evaluation figure: open-loop prediction error against the horizon, one line per model."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.common import draw_order, legend_outside, log_ticks, model_style


def error_vs_horizon_figure(mean_normalised: Mapping[str, Mapping[int, float]], title: str):
    """Normalised RMS error (mean over states, pipeline/prediction.py) against the horizon H,
    ``mean_normalised[model][H]``, log y; returns the figure (the caller saves it)."""
    fig, ax = plt.subplots(figsize=(6.6, 3.4), layout="constrained")
    for model in draw_order(mean_normalised):
        by_h = mean_normalised[model]
        hs = sorted(by_h)
        values = np.array([by_h[h] for h in hs], dtype=np.float64)
        ax.plot(hs, np.where(values > 0, values, np.nan), marker="o", ms=4, label=model, **model_style(model))
    ax.set_yscale("log")
    ax.set_xticks(sorted({h for by_h in mean_normalised.values() for h in by_h}))
    ax.set(xlabel="horizon H [control steps]", ylabel="normalised RMS error\n(mean over states)", title=title)
    log_ticks(ax)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    legend_outside(ax, mean_normalised, title="model")
    return fig
