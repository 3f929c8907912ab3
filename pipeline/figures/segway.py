"""The paper's segway figure (Fig. 4): path through the goals, pitch, one-step prediction error."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator, ScalarFormatter

from pipeline.records import NONFINITE_PREDICTION
from pipeline.figures.common import (coinciding, draw_order, legend_outside, log_ticks, model_style,
                                     one_step_error_figure)  # noqa: F401 (re-export)

PUSH_STYLE = dict(color="0.45", lw=0.8, ls=":")  # the push instants: grey, no model's colour
FELL_STYLE = dict(marker="x", color="k", ls="none", ms=9, mew=1.5)  # where a run fell


def _equal_aspect(x: np.ndarray, y: np.ndarray) -> bool:
    """Whether an equal-aspect XY plot of the points keeps the Y spread readable (≥ 0.3 of X's)."""
    return np.ptp(y) >= 0.3 * np.ptp(x)


def path_figure(runs: dict[str, dict], goals: np.ndarray, radius: float,
                title: str = "Goal reaching in PyBullet") -> Figure:
    """(X, Y) of each closed loop, the goals with their reach radius; equal axes where the path's
    Y spread allows it (else stretched, and the title says so); the legend beside the axes."""
    fig, ax = plt.subplots(figsize=(7.6, 4.8))
    for k, (gx, gy) in enumerate(goals):
        ax.add_patch(plt.Circle((gx, gy), radius, fill=False, ls="--", color="0.6"))
        ax.annotate(f"goal {k + 1}", (gx, gy), textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.plot(goals[:, 0], goals[:, 1], "k*", ms=10)
    paths = {name: np.vstack([run.x[:1], run.x_next]) for name, run in runs.items()}
    for name in draw_order(runs):
        run, x = runs[name], paths[name]
        label = f"{name}: {run.meta['goals_reached']}/{len(goals)} goals" + (" (fell)" if run.meta["fell"] else "")
        ax.plot(x[:, 0], x[:, 1], label=label, **model_style(name))
        if run.meta["fell"]:
            ax.plot(x[-1, 0], x[-1, 1], **FELL_STYLE)
    xs = np.concatenate([*(p[:, 0] for p in paths.values()), goals[:, 0] - radius, goals[:, 0] + radius])
    ys = np.concatenate([*(p[:, 1] for p in paths.values()), goals[:, 1] - radius, goals[:, 1] + radius])
    equal = _equal_aspect(xs, ys)
    ax.set(xlabel="X [m]", ylabel="Y [m]", title=f"{title}\n(circles: reach radius"
           + (")" if equal else "; Y stretched, axes not to scale)"), aspect="equal" if equal else "auto")
    if not equal:  # Y zoomed to the paths: their lateral error and the overshoot past the goal show
        py = np.concatenate([*(p[:, 1] for p in paths.values()), goals[:, 1]])
        pad = max(0.15 * np.ptp(py), 0.02)
        ax.set_ylim(py.min() - pad, py.max() + pad)
    names = [f"{n}: {runs[n].meta['goals_reached']}/{len(goals)} goals" + (" (fell)" if runs[n].meta["fell"] else "")
             for n in runs]
    legend_outside(ax, names)
    return fig


def pitch_figure(runs: dict[str, dict], psi_index: int, psi_eq: float) -> Figure:
    """ψ over time for each controller, with the nominal model's equilibrium pitch."""
    fig, ax = plt.subplots(figsize=(7.8, 3.2))
    for name in draw_order(runs):
        run = runs[name]
        ax.plot(run.t + run.period, run.x_next[:, psi_index], label=name, **model_style(name))
    ax.axhline(psi_eq, color="k", lw=0.6, ls="--", label="ψ_eq (nominal model)")
    ax.set(xlabel="t [s]", ylabel="ψ [rad]", title="Body pitch")
    legend_outside(ax, runs)
    return fig


def points_figure(rows: list[dict], goals_total: int) -> Figure:
    """Goals reached against the number of training points K, one line per MPC model (rows carry
    ``model``; ×: the run fell), the widest line and largest markers first; ticks at the grid's K."""
    fig, ax = plt.subplots(figsize=(7.2, 3.2))
    models = list(dict.fromkeys(r["model"] for r in rows))
    for rank, model in enumerate(draw_order(models)):
        mine = [r for r in rows if r["model"] == model]
        ax.plot([r["n_train"] for r in mine], [r["goals_reached"] for r in mine], marker="o", ms=9 - 1.5 * rank,
                label=model, **model_style(model))
    fell = [r for r in rows if r["fell"]]
    if fell:
        ax.plot([r["n_train"] for r in fell], [r["goals_reached"] for r in fell], label="fell", **FELL_STYLE)
    ax.axhline(goals_total, color="k", ls="--", lw=0.6, label=f"all {goals_total} goals")
    ax.set_xscale("log")
    ax.set_xticks(sorted({r["n_train"] for r in rows}))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set(xlabel="training points K (clusters of the collected transitions)", ylabel="goals reached",
           title="Goals reached against training-set size")
    legend_outside(ax, models)
    return fig


def _columns(runs: dict) -> list[list[str]]:
    """The controllers of the push figure, one column each; runs whose states coincide share one."""
    merged = {n for group, _, _ in coinciding(runs) for n in group[1:]}
    groups = {group[0]: group for group, _, _ in coinciding(runs)}
    return [groups.get(n, [n]) for n in runs if n not in merged]


def push_figure(runs: dict[str, dict], psi_index: int, psi_eq: float, torque_constant: float,
                push_times: list[float], title: str = "") -> Figure:
    """Figs. 6-7: wheel torques T_l, T_r, pitch and one-step error of each controller under pushes,
    up to three controllers a row (identical runs share a column), each row's y axis shared."""
    columns = _columns(runs)
    ncol = min(3, len(columns))
    blocks = math.ceil(len(columns) / ncol)
    fig, axes = plt.subplots(3 * blocks, ncol, figsize=(3.8 * ncol, 1.8 * 3 * blocks + 0.9), sharex=True,
                             squeeze=False)
    for kind in range(3):  # one y range per kind of row: equal heights mean equal swings
        for ax in axes[kind::3].flat[1:]:
            ax.sharey(axes[kind, 0])
    for k, group in enumerate(columns):
        name, run = group[0], runs[group[0]]
        top, col = 3 * (k // ncol), k % ncol
        ax_u, ax_psi, ax_err = axes[top:top + 3, col]
        t, style = run.t, model_style(name)
        ax_u.step(t, torque_constant * run.u[:, 0], where="post", color="0.15", lw=0.9, label="T_l")
        ax_u.step(t, torque_constant * run.u[:, 1], where="post", color="0.6", lw=0.9, ls="--", label="T_r")
        fell = " (fell)" if run.meta["fell"] else ""
        ax_u.set_title(f"{' = '.join(group)}: {run.meta['pushes_survived']}/{len(push_times)} pushes survived{fell}",
                       fontsize=9)
        ax_psi.plot(t + run.period, run.x_next[:, psi_index], **style)
        ax_psi.axhline(psi_eq, color="k", lw=0.6, ls="--", label="ψ_eq (nominal model)")
        ax_err.semilogy(t, np.maximum(run.one_step_error, 1e-12), **style)
        ax_err.set_xlabel("t [s]")
        ax_err.xaxis.set_tick_params(labelbottom=True)
        for ax in (ax_u, ax_psi, ax_err):
            for tp in push_times:
                ax.axvline(tp, **PUSH_STYLE)
    for k in range(len(columns), blocks * ncol):  # the empty places of the last row
        for ax in axes[3 * (k // ncol):3 * (k // ncol) + 3, k % ncol]:
            ax.set_visible(False)
    for top in range(0, 3 * blocks, 3):
        axes[top, 0].set_ylabel("wheel torque [N·m]")
        axes[top + 1, 0].set_ylabel("ψ [rad]")
        axes[top + 2, 0].set_ylabel("one-step error\n‖x̂ − x‖₂ (state units)")
    for ax in axes[2::3].flat:
        if ax.get_visible():
            log_ticks(ax)
    handles = [Line2D([], [], color="0.15", lw=0.9, label="T_l"),
               Line2D([], [], color="0.6", lw=0.9, ls="--", label="T_r"),
               Line2D([], [], color="k", lw=0.6, ls="--", label="ψ_eq (nominal model)"),
               Line2D([], [], **PUSH_STYLE, label="push")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles))
    if title:
        fig.suptitle(title)
    return fig


def sweep_figure(rows: list[dict]) -> Figure:
    """Fraction of the pushes each controller survives against the push impulse; an open marker
    where a lost push ended on a non-finite prediction (not a fall)."""
    fig, ax = plt.subplots(figsize=(7.2, 3.4))
    models = list(dict.fromkeys(r["model"] for r in rows))
    for model in draw_order(models):
        mine = sorted((r for r in rows if r["model"] == model), key=lambda r: r["impulse"])
        style = model_style(model)
        ax.plot([r["impulse"] for r in mine], [r["pushes_survived"] / r["pushes"] for r in mine], marker="o",
                label=model, **style)
        odd = [r for r in mine if r["pushes_survived"] < r["pushes"] and r.get("stop_reason") == NONFINITE_PREDICTION]
        if odd:
            ax.plot([r["impulse"] for r in odd], [r["pushes_survived"] / r["pushes"] for r in odd], ls="none",
                    marker="o", ms=9, mfc="white", mec=style.get("color", "k"), mew=1.5, zorder=3)
    if any(r.get("stop_reason") == NONFINITE_PREDICTION for r in rows if r["pushes_survived"] < r["pushes"]):
        ax.plot([], [], ls="none", marker="o", ms=9, mfc="white", mec="k", label="stopped: non-finite prediction")
    ax.set_xticks(sorted({r["impulse"] for r in rows}))
    ax.set(xlabel="push impulse [N·s]", ylabel="fraction of pushes survived", ylim=(-0.05, 1.05),
           title="Pushes on the robustness test plant (one run per impulse)")
    legend_outside(ax, models)
    return fig
