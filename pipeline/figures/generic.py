"""Figures for any system: every state and input of each closed loop over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from pipeline.figures.common import model_style, save, without_wraps
from pipeline.systems.base import Coordinates, wrap_angle


def trajectory_figure(path: Path, runs: dict, coords: Coordinates, target, title: str, dpi: int) -> None:
    """One panel per state (angles wrapped, the target dashed) and per input, each model a line."""
    rows = coords.nx + coords.nu
    fig, axes = plt.subplots(rows, 1, figsize=(7, 1.7 * rows + 0.6), sharex=True)
    angles = set(coords.angle_indices)
    for name, run in runs.items():
        t, style = run.t + run.period, model_style(name)
        for i in range(coords.nx):
            trace = without_wraps(t, wrap_angle(run.x_next[:, i])) if i in angles else (t, run.x_next[:, i])
            axes[i].plot(*trace, label=name, **style)
        for j in range(coords.nu):
            axes[coords.nx + j].step(run.t, run.u[:, j], where="post", label=name, **style)
    for i, state in enumerate(coords.state_names):
        axes[i].axhline(target[i], color="k", lw=0.6, ls="--")
        axes[i].set_ylabel(f"wrap({state})" if i in angles else state)
    for j, name in enumerate(coords.input_names):
        axes[coords.nx + j].set_ylabel(name)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(title="MPC model", fontsize=8)
    axes[0].set_title(title)
    save(fig, path, dpi)
