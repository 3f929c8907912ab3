"""Figure helpers shared by every system: deterministic PNG writing, the one-step error plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.artifacts import write_atomic

_META = {"Software": None}  # no version stamp: identical data give identical PNG bytes


def save(fig, path: Path, dpi: int) -> None:
    """Write ``fig`` as PNG atomically and close it."""
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png", metadata=_META))
    plt.close(fig)


def one_step_error_figure(path: Path, runs: dict[str, dict], dpi: int) -> None:
    """‖x̂_{t+1|t} − x_{t+1}‖₂ over time for each controller's model."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, run in runs.items():
        ax.semilogy(run.t, np.maximum(run.one_step_error, 1e-12), label=name)
    ax.set(xlabel="t [s]", ylabel="one-step prediction error", title="First predicted state vs realised")
    ax.legend(title="MPC model", fontsize=8)
    save(fig, path, dpi)
