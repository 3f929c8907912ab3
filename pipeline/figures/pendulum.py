"""The paper's pendulum figures: Fig. 2 (data, estimated phase portrait, error map), Fig. 3 (swing-up)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.figures.common import model_style, one_step_error_figure, without_wraps, save as _save  # noqa: F401
from pipeline.systems.base import wrap_angle

def dataset_figure(path: Path, phase_x: np.ndarray, swing_x: np.ndarray, swing_u: np.ndarray, dpi: int) -> None:
    """Fig. 2a: the training states (phase set, unactuated; swing-up set coloured by u)."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ax.scatter(phase_x[:, 0], phase_x[:, 1], marker="o", facecolors="none", edgecolors="k",
               label=f"phase set (u = 0, n = {len(phase_x)})")
    sc = ax.scatter(swing_x[:, 0], swing_x[:, 1], c=swing_u[:, 0], cmap="coolwarm", marker="^",
                    vmin=-0.6, vmax=0.6, label=f"swing-up set (n = {len(swing_x)})")
    fig.colorbar(sc, ax=ax, label="u [N·m]")
    ax.set(xlabel="θ [rad]", ylabel="θ̇ [rad/s]", title="Training data", xlim=(-np.pi, np.pi), ylim=(-5, 5))
    ax.legend(loc="upper right", fontsize=7)
    _save(fig, path, dpi)


def phase_figure(path: Path, grid_x: np.ndarray, xdot_est: np.ndarray, xdot_true: np.ndarray,
                 data_x: np.ndarray, n: int, dpi: int) -> None:
    """Fig. 2b: streamlines of the estimated field A_c x + B_c u + C_c next to the true field."""
    th = grid_x[:, 0].reshape(n, n)
    td = grid_x[:, 1].reshape(n, n)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, field, title in ((axes[0], xdot_est, "GP estimate (derived affine model)"),
                             (axes[1], xdot_true, "True dynamics")):
        u_, v_ = field[:, 0].reshape(n, n), field[:, 1].reshape(n, n)
        ax.streamplot(th[0], td[:, 0], u_, v_, density=1.2, color=np.hypot(u_, v_), cmap="viridis",
                      linewidth=0.8)
        ax.scatter(data_x[:, 0], data_x[:, 1], s=14, c="r", zorder=3, label="training data")
        ax.set(xlabel="θ [rad]", title=title, xlim=(th.min(), th.max()), ylim=(td.min(), td.max()))
    axes[0].set_ylabel("θ̇ [rad/s]")
    axes[0].legend(loc="upper right", fontsize=7)
    _save(fig, path, dpi)


def error_figure(path: Path, grid_x: np.ndarray, error: np.ndarray, data_x: np.ndarray, n: int,
                 rel_rms: float, dpi: int) -> None:
    """Fig. 2c: heat map of ‖ẋ_true − ẋ_est‖₂ with the data overlaid."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    th, td = grid_x[:, 0].reshape(n, n), grid_x[:, 1].reshape(n, n)
    mesh = ax.pcolormesh(th, td, error.reshape(n, n), shading="auto", cmap="magma")
    fig.colorbar(mesh, ax=ax, label="‖ẋ − ẋ̂‖₂ (θ̇ in rad/s, θ̈ in rad/s²)")
    ax.scatter(data_x[:, 0], data_x[:, 1], s=14, c="c", edgecolors="k", label="training data")
    ax.set(xlabel="θ [rad]", ylabel="θ̇ [rad/s]", title=f"Phase-plot error (relative RMS {rel_rms:.1e})")
    ax.legend(loc="upper right", fontsize=7)
    _save(fig, path, dpi)


def swingup_figure(path: Path, runs: dict[str, dict], dpi: int) -> None:
    """Fig. 3a: θ (wrapped), θ̇ and u over time for each model's closed loop."""
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for name, run in runs.items():
        t, style = run.t + run.period, model_style(name)
        axes[0].plot(*without_wraps(t, wrap_angle(run.x_next[:, 0])), label=name, **style)
        axes[1].plot(t, run.x_next[:, 1], label=name, **style)
        axes[2].step(run.t, run.u[:, 0], where="post", label=name, **style)
    axes[0].axhline(0.0, color="k", lw=0.5)
    axes[0].set_ylabel("wrap(θ) [rad]")
    axes[1].set_ylabel("θ̇ [rad/s]")
    axes[2].set(ylabel="u [N·m]", xlabel="t [s]")
    axes[0].legend(title="MPC model")
    axes[0].set_title("Swing-up from (−π, 0), |u| ≤ 0.6")
    _save(fig, path, dpi)


def seed_figure(path: Path, seeds: list[int], rel_errors: list[float], times: dict[str, list], dpi: int) -> None:
    """Spread across seeds: phase-plot relative error and swing-up time per seed."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].semilogy(seeds, rel_errors, "o")
    axes[0].axhline(0.01, color="r", ls="--", label="target 0.01")
    axes[0].set(xlabel="seed", ylabel="phase rel. RMS error", title="Phase-plot accuracy per seed")
    axes[0].legend()
    for name, values in times.items():
        vals = [np.nan if v is None else v for v in values]
        axes[1].plot(seeds, vals, "o", label=name)
        failed = [s for s, v in zip(seeds, values) if v is None]
        if failed:
            axes[1].plot(failed, [0.0] * len(failed), "x", color="r", label=f"{name}: failed")
    axes[1].set(xlabel="seed", ylabel="time to upright [s]", title="Swing-up per seed")
    axes[1].legend(fontsize=7)
    _save(fig, path, dpi)
