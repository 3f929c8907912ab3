"""Figure helpers shared by every system: one style, a line style per MPC model, angle traces
without wrap jumps, deterministic PNG writing, the one-step error plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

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


def without_wraps(t: np.ndarray, angle: np.ndarray, period: float = 2 * np.pi) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) with a NaN between samples where a wrapped angle jumps by more than half a
    period, so a line plot shows the wrap as a gap instead of a vertical stroke."""
    jumps = np.flatnonzero(np.abs(np.diff(angle)) > period / 2) + 1
    return (np.insert(np.asarray(t, dtype=np.float64), jumps, np.nan),
            np.insert(np.asarray(angle, dtype=np.float64), jumps, np.nan))


def save(fig, path: Path, dpi: int) -> None:
    """Write ``fig`` as PNG atomically and close it."""
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png", metadata=_META))
    plt.close(fig)


def one_step_error_figure(path: Path, runs: dict[str, dict], dpi: int) -> None:
    """‖x̂_{t+1|t} − x_{t+1}‖₂ over time for each controller's model."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, run in runs.items():
        ax.semilogy(run.t, np.maximum(run.one_step_error, 1e-12), label=name, **model_style(name))
    ax.set(xlabel="t [s]", ylabel="‖x̂ₜ₊₁|ₜ − xₜ₊₁‖₂ (state units)",
           title="One-step prediction error: the plan's first predicted state against the plant's")
    ax.legend(title="MPC model", fontsize=8)
    save(fig, path, dpi)
