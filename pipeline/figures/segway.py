"""The paper's segway figure (Fig. 4): path through the goals, pitch, one-step prediction error."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.common import model_style, one_step_error_figure, save as _save  # noqa: F401 (re-export)


def path_figure(path: Path, runs: dict[str, dict], goals: np.ndarray, radius: float, dpi: int) -> None:
    """(X, Y) of each closed loop, the goals with their reach radius."""
    fig, ax = plt.subplots(figsize=(6, 5.5))
    for k, (gx, gy) in enumerate(goals):
        ax.add_patch(plt.Circle((gx, gy), radius, fill=False, ls="--", color="0.6"))
        ax.annotate(f"goal {k + 1}", (gx, gy), textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.plot(goals[:, 0], goals[:, 1], "k*", ms=10)
    for name, run in runs.items():
        x = np.vstack([run.x[:1], run.x_next])
        label = f"{name}: {run.meta['goals_reached']}/{len(goals)} goals" + (" (fell)" if run.meta["fell"] else "")
        ax.plot(x[:, 0], x[:, 1], label=label, **model_style(name))
        if run.meta["fell"]:
            ax.plot(x[-1, 0], x[-1, 1], "rx", ms=10)
    ax.set(xlabel="X [m]", ylabel="Y [m]", title="Goal reaching in PyBullet (circles: reach radius)", aspect="equal")
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def pitch_figure(path: Path, runs: dict[str, dict], psi_index: int, psi_eq: float, dpi: int) -> None:
    """ψ over time for each controller, with the equilibrium pitch."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, run in runs.items():
        ax.plot(run.t + run.period, run.x_next[:, psi_index], label=name, **model_style(name))
    ax.axhline(psi_eq, color="k", lw=0.6, ls="--", label="ψ_eq")
    ax.set(xlabel="t [s]", ylabel="ψ [rad]", title="Body pitch")
    ax.legend(fontsize=8)
    _save(fig, path, dpi)


def points_figure(path: Path, rows: list[dict], goals_total: int, dpi: int) -> None:
    """Goals reached against the number of training points K, one line per MPC model (rows carry
    ``model``; x: the run fell)."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for model in dict.fromkeys(r["model"] for r in rows):
        mine = [r for r in rows if r["model"] == model]
        ax.plot([r["n_train"] for r in mine], [r["goals_reached"] for r in mine], marker="o", label=model,
                **model_style(model))
        fell = [r for r in mine if r["fell"]]
        ax.plot([r["n_train"] for r in fell], [r["goals_reached"] for r in fell], "rx", ms=10)
    ax.axhline(goals_total, color="k", ls="--", lw=0.6)
    ax.set_xscale("log")
    ax.legend(fontsize=8)
    ax.set(xlabel="training points K (clusters of the 1000 transitions)", ylabel="goals reached",
           title="Goals reached against training-set size (x: fell)")
    _save(fig, path, dpi)


def push_figure(path: Path, runs: dict[str, dict], psi_index: int, psi_eq: float, torque_constant: float,
                push_times: list[float], dpi: int) -> None:
    """Figs. 6-7: wheel torques T_l, T_r, pitch and one-step error of each controller under pushes."""
    fig, axes = plt.subplots(3, len(runs), figsize=(5.5 * len(runs), 7), sharex=True, squeeze=False)
    for col, (name, run) in enumerate(runs.items()):
        t = run.t
        ax = axes[0, col]
        ax.step(t, torque_constant * run.u[:, 0], where="post", label="T_l")
        ax.step(t, torque_constant * run.u[:, 1], where="post", label="T_r")
        fell = " (fell)" if run.meta["fell"] else ""
        ax.set(title=f"{name}: {run.meta['pushes_survived']}/{len(push_times)} pushes survived{fell}",
               ylabel="wheel torque [N·m]")
        ax.legend(fontsize=8)
        axes[1, col].plot(t + run.period, run.x_next[:, psi_index])
        axes[1, col].axhline(psi_eq, color="k", lw=0.6, ls="--")
        axes[1, col].set(ylabel="ψ [rad]")
        axes[2, col].semilogy(t, np.maximum(run.one_step_error, 1e-12))
        axes[2, col].set(ylabel="one-step error ‖x̂ − x‖₂", xlabel="t [s]")
        for row in axes[:, col]:
            for k, tp in enumerate(push_times):
                row.axvline(tp, color="r", lw=0.6, alpha=0.5, label="push" if k == 0 else None)
        axes[1, col].legend(fontsize=7, loc="lower left")
    _save(fig, path, dpi)


def sweep_figure(path: Path, rows: list[dict], dpi: int) -> None:
    """Fraction of the pushes each controller survives against the push impulse."""
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for model in dict.fromkeys(r["model"] for r in rows):
        mine = sorted((r for r in rows if r["model"] == model), key=lambda r: r["impulse"])
        ax.plot([r["impulse"] for r in mine], [r["pushes_survived"] / r["pushes"] for r in mine], marker="o",
                label=model, **model_style(model))
    ax.set(xlabel="push impulse [N·s]", ylabel="fraction of pushes survived", ylim=(-0.05, 1.05),
           title="Pushes on the robustness test plant (one run per impulse)")
    ax.legend()
    _save(fig, path, dpi)
