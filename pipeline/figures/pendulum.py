"""The paper's pendulum figures: Fig. 2 (data, estimated phase portrait, error map), Fig. 3 (swing-up)."""

from __future__ import annotations


import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.colors import Normalize
from matplotlib.transforms import blended_transform_factory

from pipeline.figures.common import (draw_order, legend_outside, log_ticks, model_style,  # noqa: F401 (re-export)
                                     one_step_error_figure, without_wraps)
from pipeline.systems.base import wrap_angle

def dataset_figure(phase_x: np.ndarray, swing_x: np.ndarray, swing_u: np.ndarray) -> Figure:
    """Fig. 2a: the training states (phase set, unactuated; swing-up set coloured by u)."""
    fig, ax = plt.subplots(figsize=(5.8, 4.8))
    ax.scatter(phase_x[:, 0], phase_x[:, 1], marker="o", facecolors="none", edgecolors="k",
               label=f"phase set (u = 0, n = {len(phase_x)})")
    u_max = float(np.max(np.abs(swing_u[:, 0]))) if len(swing_u) else 1.0
    sc = ax.scatter(swing_x[:, 0], swing_x[:, 1], c=swing_u[:, 0], cmap="coolwarm", marker="^",
                    vmin=-u_max, vmax=u_max, edgecolors="k", linewidths=0.3,
                    label=f"swing-up set (n = {len(swing_x)})")
    fig.colorbar(sc, ax=ax, label="u [N·m]")
    ax.set(xlabel="θ [rad]", ylabel="θ̇ [rad/s]", title="Training data", xlim=(-np.pi - 0.25, np.pi + 0.25),
           ylim=(-5.4, 5.4))
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.08), ncol=2, borderaxespad=0.0)
    return fig


def phase_figure(grid_x: np.ndarray, xdot_est: np.ndarray, xdot_true: np.ndarray,
                 data_x: np.ndarray, n: int) -> Figure:
    """Fig. 2b: streamlines of the estimated field A_c x + B_c u + C_c next to the true field."""
    th = grid_x[:, 0].reshape(n, n)
    td = grid_x[:, 1].reshape(n, n)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.2), sharey=True)
    speeds = [np.hypot(f[:, 0], f[:, 1]) for f in (xdot_est, xdot_true)]
    norm = Normalize(0.0, max(float(np.max(sp)) for sp in speeds))  # one colour scale for both panels
    for ax, field, title in ((axes[0], xdot_est, "GP estimate (derived affine model)"),
                             (axes[1], xdot_true, "True dynamics")):
        u_, v_ = field[:, 0].reshape(n, n), field[:, 1].reshape(n, n)
        stream = ax.streamplot(th[0], td[:, 0], u_, v_, density=1.2, color=np.hypot(u_, v_), cmap="viridis",
                               norm=norm, linewidth=0.8)
        ax.set(xlabel="θ [rad]", title=title, xlim=(th.min(), th.max()), ylim=(td.min(), td.max()))
    axes[0].scatter(data_x[:, 0], data_x[:, 1], s=14, c="w", edgecolors="k", zorder=3, label="training data")
    axes[0].set_ylabel("θ̇ [rad/s]")
    axes[0].legend(loc="upper right")
    fig.colorbar(stream.lines, ax=axes, label="‖ẋ‖₂ (θ̇ in rad/s, θ̈ in rad/s²)")
    return fig


def error_figure(grid_x: np.ndarray, error: np.ndarray, data_x: np.ndarray, n: int,
                 rel_rms: float) -> Figure:
    """Fig. 2c: heat map of ‖ẋ_true − ẋ_est‖₂ with the data overlaid."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    th, td = grid_x[:, 0].reshape(n, n), grid_x[:, 1].reshape(n, n)
    mesh = ax.pcolormesh(th, td, error.reshape(n, n), shading="auto", cmap="magma")
    fig.colorbar(mesh, ax=ax, label="‖ẋ − ẋ̂‖₂ (θ̇ in rad/s, θ̈ in rad/s²)")
    ax.scatter(data_x[:, 0], data_x[:, 1], s=14, c="c", edgecolors="k", label="training data")
    ax.set(xlabel="θ [rad]", ylabel="θ̇ [rad/s]", title=f"Phase-plot error (relative RMS {rel_rms:.1e})")
    ax.legend(loc="upper right")
    return fig


def swingup_figure(runs: dict[str, dict], u_max: float | None = None,
                   upright: dict[str, float | None] | None = None) -> Figure:
    """Fig. 3a: θ (wrapped), θ̇ and u over time for each model's closed loop (widest line first);
    ``upright``: each model's time to upright, marked on the θ panel."""
    fig, axes = plt.subplots(3, 1, figsize=(7.8, 7), sharex=True)
    for name in draw_order(runs):
        run = runs[name]
        t, style = run.t + run.period, model_style(name)
        axes[0].plot(*without_wraps(t, wrap_angle(run.x_next[:, 0])), label=name, **style)
        axes[1].plot(t, run.x_next[:, 1], label=name, **style)
        axes[2].step(run.t, run.u[:, 0], where="post", label=name, **style)
    axes[0].axhline(0.0, color="k", lw=0.5)
    axes[0].set_ylabel("wrap(θ) [rad]")
    axes[1].set_ylabel("θ̇ [rad/s]")
    axes[2].set(ylabel="u [N·m]", xlabel="t [s]")
    at: dict[float, list[str]] = {}
    for name, time in (upright or {}).items():
        if time is not None:
            at.setdefault(round(float(time), 9), []).append(name)
    for time, names in at.items():  # one marker per time: coinciding models share it
        color = model_style(names[0]).get("color", "k") if len(names) == 1 else "k"
        axes[0].plot([time], [0.0], marker="v", ms=8, ls="none", color=color,
                     label=f"upright at {time:.3g} s: {', '.join(names)}")
    legend_outside(axes[0], runs, title="MPC model")
    axes[0].set_title("Swing-up from (−π, 0)" + (f", |u| ≤ {u_max:g} N·m" if u_max is not None else ""))
    return fig


def seed_figure(seeds: list[int], rel_errors: list[float], times: dict[str, list], target: float = 0.01) -> Figure:
    """Spread across seeds: phase-plot relative error and swing-up time per seed; a model's seeds
    side by side (a small offset each), a failed swing-up as a × on the "failed" row below the times."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    axes[0].semilogy(seeds, rel_errors, "o", color="C0")
    axes[0].axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:g}")
    lo = min([*(e for e in rel_errors if e > 0), target])
    axes[0].set_ylim(lo / 1.6, max([*rel_errors, target]) * 1.6)
    axes[0].set(xlabel="seed", ylabel="phase rel. RMS error", title="Phase-plot accuracy per seed", xticks=seeds)
    log_ticks(axes[0])
    axes[0].legend()
    ax = axes[1]
    names = list(times)
    width = 0.6 / max(len(names), 1)
    done = [v for vals in times.values() for v in vals if v is not None]
    for k, name in enumerate(names):
        x = np.asarray(seeds, dtype=np.float64) + (k - (len(names) - 1) / 2) * width
        vals = np.array([np.nan if v is None else v for v in times[name]], dtype=np.float64)
        color = model_style(name).get("color", f"C{k}")
        ax.plot(x, vals, "o", ms=5, color=color, label=name if np.isfinite(vals).any() else f"{name} (never upright)")
        failed = np.isnan(vals)
        if failed.any():
            ax.plot(x[failed], np.full(failed.sum(), 0.06), "x", ms=6, mew=1.5, color=color,
                    transform=blended_transform_factory(ax.transData, ax.transAxes))
    lo, hi = (min(done), max(done)) if done else (0.0, 1.0)
    pad = max(0.1 * (hi - lo), 0.05 * hi, 0.05)
    span = hi - lo + 2 * pad
    ax.set_ylim(lo - pad - 0.2 * span, hi + pad)  # the bottom 1/6 of the axes: the "failed" row
    floor = lo - pad - 0.08 * span
    ax.axhline(floor, color="0.6", lw=0.6)
    ax.set_yticks([y for y in ax.get_yticks() if floor < y <= hi + pad])  # no time tick on the "failed" row
    ax.text(-0.01, 0.06, "failed", transform=ax.transAxes, ha="right", va="center")
    ax.set(xlabel="seed", ylabel="time to upright [s]", title="Swing-up per seed (×: failed)", xticks=seeds)
    legend_outside(ax, names)
    return fig
