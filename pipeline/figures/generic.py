"""Figures for any system: every state and input of each closed loop over time."""

from __future__ import annotations

import re
import unicodedata

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from pipeline.figures.common import draw_order, legend_outside, model_style, without_wraps
from pipeline.systems.base import Coordinates, wrap_angle

_GREEK = {"theta": "θ", "psi": "ψ", "phi": "φ", "alpha": "α", "beta": "β", "omega": "ω", "gamma": "γ"}


def symbol(name: str) -> str:
    """A coordinate's name as written in the figures: Greek letters, ``_dot`` as a dot (θ̇, ṗ)."""
    dots = 0
    while name.endswith("_dot"):
        name, dots = name[:-4], dots + 1
    base = _GREEK.get(name, name)
    if dots and re.fullmatch(r"\w", base):
        return unicodedata.normalize("NFC", base + "\u0307" * dots)
    return base + "'" * dots


def axis_label(coords: Coordinates, name: str, wrapped: bool = False) -> str:
    """'wrap(θ) [rad]', 'ṗ [m/s]', 'F [N]': the symbol, and the unit where the coordinates carry one."""
    unit = coords.unit(name)
    text = f"wrap({symbol(name)})" if wrapped else symbol(name)
    return f"{text} [{unit}]" if unit else text


def trajectory_figure(runs: dict, coords: Coordinates, target, title: str, tolerance=None) -> Figure:
    """One panel per state (angles wrapped, the target dashed, ``tolerance`` about it shaded where
    it fits the panel) and per input, each model a line (the widest first); the legend beside."""
    rows = coords.nx + coords.nu
    fig, axes = plt.subplots(rows, 1, figsize=(8, 1.7 * rows + 0.6), sharex=True)
    angles = set(coords.angle_indices)
    for name in draw_order(runs):
        run = runs[name]
        t, style = run.t + run.period, model_style(name)
        for i in range(coords.nx):
            trace = without_wraps(t, wrap_angle(run.x_next[:, i])) if i in angles else (t, run.x_next[:, i])
            axes[i].plot(*trace, label=name, **style)
        for j in range(coords.nu):
            axes[coords.nx + j].step(run.t, run.u[:, j], where="post", label=name, **style)
    for i, state in enumerate(coords.state_names):
        ax = axes[i]
        ax.axhline(target[i], color="k", lw=0.6, ls="--")
        if tolerance is not None:
            lo, hi = ax.get_ylim()
            if 2 * tolerance[i] < hi - lo:  # a band wider than the panel says nothing
                ax.axhspan(target[i] - tolerance[i], target[i] + tolerance[i], color="0.85", alpha=0.6, lw=0, zorder=0)
                ax.set_ylim(lo, hi)
        ax.set_ylabel(axis_label(coords, state, i in angles))
    for j, name in enumerate(coords.input_names):
        axes[coords.nx + j].set_ylabel(axis_label(coords, name))
    axes[-1].set_xlabel("t [s]")
    legend_outside(axes[0], runs, title="MPC model")
    axes[0].set_title(title)
    return fig
