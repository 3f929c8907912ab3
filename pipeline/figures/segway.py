"""The paper's segway figure (Fig. 4): path through the goals, pitch, one-step prediction error."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.pendulum import _save


def path_figure(path: Path, runs: dict[str, dict], goals: np.ndarray, radius: float, dpi: int) -> None:
    """(X, Y) of each closed loop, the goals with their reach radius."""
    fig, ax = plt.subplots(figsize=(6, 5.5))
    for k, (gx, gy) in enumerate(goals):
        ax.add_patch(plt.Circle((gx, gy), radius, fill=False, ls="--", color="0.6"))
        ax.annotate(f"goal {k + 1}", (gx, gy), textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.plot(goals[:, 0], goals[:, 1], "k*", ms=10)
    for name, run in runs.items():
        x = np.vstack([run["x"][:1], run["x_next"]])
        label = f"{name}: {run['meta']['goals_reached']}/{len(goals)} goals" + (" (fell)" if run["meta"]["fell"] else "")
        ax.plot(x[:, 0], x[:, 1], label=label)
        if run["meta"]["fell"]:
            ax.plot(x[-1, 0], x[-1, 1], "rx", ms=10)
    ax.set(xlabel="X [m]", ylabel="Y [m]", title="Goal reaching in PyBullet", aspect="equal")
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def pitch_figure(path: Path, runs: dict[str, dict], psi_index: int, psi_eq: float, dpi: int) -> None:
    """ψ over time for each controller, with the equilibrium pitch."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, run in runs.items():
        ax.plot(run["t"] + run["period"], run["x_next"][:, psi_index], label=name)
    ax.axhline(psi_eq, color="k", lw=0.6, ls="--", label="ψ_eq")
    ax.set(xlabel="t [s]", ylabel="ψ [rad]", title="Body pitch")
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def one_step_error_figure(path: Path, runs: dict[str, dict], dpi: int) -> None:
    """‖x̂_{t+1|t} − x_{t+1}‖₂ over time for each controller's model."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, run in runs.items():
        ax.semilogy(run["t"], np.maximum(run["one_step_error"], 1e-12), label=name)
    ax.set(xlabel="t [s]", ylabel="one-step prediction error", title="First predicted state vs realised")
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def points_figure(path: Path, rows: list[dict], goals_total: int, dpi: int) -> None:
    """Goals reached by the GP-MPC against the number of training points K."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ks = [r["n_train"] for r in rows]
    ax.plot(ks, [r["goals_reached"] for r in rows], "o-")
    for r in rows:
        if r["fell"]:
            ax.plot(r["n_train"], r["goals_reached"], "rx", ms=10)
    ax.axhline(goals_total, color="k", ls="--", lw=0.6)
    ax.set(xlabel="training points K (clusters of the 1000 transitions)", ylabel="goals reached",
           title="GP-MPC against training-set size (x: fell)")
    _save(fig, path, dpi)
