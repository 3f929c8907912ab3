"""Figure helpers shared by every system: one style, a line style per MPC model, angle traces
without wrap jumps, deterministic PNG writing, the one-step error plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogFormatterSciNotation, LogLocator, NullFormatter

from pipeline.artifacts import write_atomic
from pipeline.config import tightened_base

_META = {"Software": None}  # no version stamp: identical data give identical PNG bytes

# One style for every figure: constrained layout (no clipped labels), a light grid, small legends.
STYLE = {"figure.constrained_layout.use": True, "axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5,
         "legend.fontsize": 8, "legend.framealpha": 0.8}
plt.rcParams.update(STYLE)

# Per MPC model: colour and dash, so that coinciding closed loops stay visible (a wider solid
# line under narrower dashed and dotted ones).
_MODEL_STYLE = {"gp": dict(color="C0", ls="-", lw=2.6, alpha=0.75),
                "gp_affine": dict(color="C2", ls="--", lw=1.8),
                "gp_select": dict(color="C6", ls=(0, (2, 2)), lw=1.2),  # always coincides with gp or gp_affine
                "affine": dict(color="C1", ls=":", lw=1.8),
                "gp_residual": dict(color="C4", ls=(0, (5, 1, 1, 1)), lw=1.6),
                "gp_sparse": dict(color="C3", ls=(0, (3, 1)), lw=1.6),
                "gp_tight": dict(color="C5", ls=(0, (1, 1)), lw=2.0),
                "true": dict(color="k", ls="-.", lw=1.1),
                "nominal": dict(color="k", ls="-.", lw=1.1)}


def model_style(name: str) -> dict:
    """Line keyword arguments for the closed loop of MPC model ``name`` (others: matplotlib's cycle);
    an uncertainty-aware ``<model>_tight`` without a style of its own: its model's colour, dotted."""
    base = tightened_base(name)
    if name not in _MODEL_STYLE and base in _MODEL_STYLE:
        return {**_MODEL_STYLE[base], "ls": (0, (1, 1)), "lw": 2.0}
    return dict(_MODEL_STYLE.get(name, {}))


def draw_order(names) -> list[str]:
    """``names`` with the widest line first (stable), so narrower lines drawn later stay visible."""
    return sorted(names, key=lambda n: -model_style(n).get("lw", 1.5))


def legend_in_order(ax, names, **kwargs):
    """A legend with the entries of ``names`` first, in that order (then any other labelled artist)."""
    handles, labels = ax.get_legend_handles_labels()
    by_label = dict(zip(labels, handles))
    order = [n for n in names if n in by_label] + [lab for lab in by_label if lab not in names]
    return ax.legend([by_label[n] for n in order], order, **kwargs)


def legend_outside(ax, names=(), **kwargs):
    """The legend to the right of ``ax`` (never over its data), entries of ``names`` first."""
    return legend_in_order(ax, list(names), loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                           **kwargs)


def log_ticks(ax, axis: str = "y") -> None:
    """Labels on a log axis at 1, 2 and 5 × 10^k where it spans under three decades, at the decades
    otherwise; never on the minor ticks. Call once the limits are final."""
    lo, hi = ax.get_ylim() if axis == "y" else ax.get_xlim()
    subs = (1.0, 2.0, 5.0) if np.log10(hi / lo) < 3 else (1.0,)
    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_locator(LogLocator(base=10, subs=subs))
    target.set_major_formatter(FuncFormatter(_tick_label) if len(subs) > 1 else LogFormatterSciNotation())
    target.set_minor_formatter(NullFormatter())


def _tick_label(value: float, _pos=None) -> str:
    """'0.05', '2', or '2×10⁻⁵' outside [10⁻³, 10⁴): every labelled log tick written in full."""
    if value <= 0:
        return ""
    if 1e-3 <= value < 1e4:
        return f"{value:g}"
    exp = int(np.floor(np.log10(value) + 1e-9))
    mant = value / 10.0 ** exp
    return f"$10^{{{exp}}}$" if abs(mant - 1) < 1e-6 else f"${mant:g}\\times10^{{{exp}}}$"


def coinciding(runs: dict, rel_tol: float = 1e-3) -> list[tuple[list[str], float, float]]:
    """Groups of runs (two or more) whose states agree at every step to within ``rel_tol`` of each
    state's range over all runs (over their common steps; lengths within 2 % where ``rel_tol`` >
    1e-3, equal otherwise), each with the largest absolute and the largest relative state difference."""
    names = [n for n in runs if len(runs[n].t)]
    if not names:
        return []
    span = np.ptp(np.vstack([runs[n].x_next for n in names]), axis=0)
    span = np.where(span > 0, span, 1.0)

    def diff(a, b):
        xa, xb = runs[a].x_next, runs[b].x_next
        if len(xa) != len(xb) and (rel_tol <= 1e-3 or abs(len(xa) - len(xb)) > 0.02 * max(len(xa), len(xb))):
            return None
        n = min(len(xa), len(xb))
        d = np.abs(xa[:n] - xb[:n])
        return float(np.max(d)), float(np.max(d / span))

    groups, left = [], list(names)
    while left:
        first, rest = left[0], left[1:]
        found = {n: diff(first, n) for n in rest}
        same = [n for n, d in found.items() if d is not None and d[1] <= rel_tol]
        if same:
            groups.append(([first, *same], max(found[n][0] for n in same), max(found[n][1] for n in same)))
        left = [n for n in rest if n not in same]
    return groups


def coinciding_text(runs: dict, exact: float = 1e-3, overlap: float = 0.05) -> str:
    """A caption sentence naming the runs whose curves lie on each other: to within ``exact`` of
    each state's range ("coincide"), or within ``overlap`` ("overlap at this scale"); '' where none do."""
    parts = [f"{names_and(g)} are identical" if worst == 0 else f"{names_and(g)} coincide (largest state difference {worst:.1g})"
             for g, worst, _ in coinciding(runs, exact)]
    close = [(g, rel) for g, _, rel in coinciding(runs, overlap) if not any(set(g) <= set(e) for e, _, _ in
                                                                          coinciding(runs, exact))]
    parts += [f"{names_and(g)} differ by at most {rel:.0%} of a state's range, so their curves overlap at this scale"
              for g, rel in close]
    return (" " + "; ".join(parts) + " (the widest line drawn first).") if parts else ""


def names_and(names: list[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def without_wraps(t: np.ndarray, angle: np.ndarray, period: float = 2 * np.pi) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) with a NaN between samples where a wrapped angle jumps by more than half a
    period, so a line plot shows the wrap as a gap instead of a vertical stroke."""
    jumps = np.flatnonzero(np.abs(np.diff(angle)) > period / 2) + 1
    return (np.insert(np.asarray(t, dtype=np.float64), jumps, np.nan),
            np.insert(np.asarray(angle, dtype=np.float64), jumps, np.nan))


def save(fig, path: Path, dpi: int) -> None:
    """The one writer of the figures (the figure functions return theirs): ``fig`` as PNG,
    atomically, then closed."""
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png", metadata=_META))
    plt.close(fig)


ONE_STEP_WINDOW_S = 1.0  # the one-step error figure's rolling-median window [s] (captions quote it)


def rolling_median(values: np.ndarray, window: int) -> np.ndarray:
    """The median of each sample's centred window of ``window`` samples (shorter at the ends)."""
    values = np.asarray(values, dtype=np.float64)
    half = max(int(window), 1) // 2
    return np.array([np.median(values[max(0, i - half):i + half + 1]) for i in range(len(values))])


def one_step_error_figure(runs: dict[str, dict], window_s: float = ONE_STEP_WINDOW_S) -> Figure:
    """‖x̂_{t+1|t} − x_{t+1}‖₂ over time for each controller's model: each raw trace thin and faint,
    its rolling median over ``window_s`` seconds in the model's line style."""
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    for name in draw_order(runs):
        run, style = runs[name], model_style(name)
        err = np.maximum(run.one_step_error, 1e-12)
        raw = ax.semilogy(run.t, err, lw=0.5, alpha=0.3, color=style.get("color"))
        smooth = {**style, "color": style.get("color", raw[0].get_color())}
        ax.semilogy(run.t, rolling_median(err, round(window_s / run.period)), label=name, **smooth)
    ax.set(xlabel="t [s]", ylabel="‖x̂ₜ₊₁|ₜ − xₜ₊₁‖₂ (state units)",
           title="One-step prediction error")
    log_ticks(ax)
    legend_outside(ax, runs, title=f"MPC model\n(lines: {window_s:g} s\nrolling median;\nfaint: raw)")
    return fig
