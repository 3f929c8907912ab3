"""The plant interface: something that holds an input for T seconds and reports the state."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Plant(ABC):
    """A simulated (or real) system driven with sample-and-hold inputs."""

    nx: int
    nu: int

    @abstractmethod
    def reset(self, x: np.ndarray) -> None:
        """Put the plant in state ``x`` (nx,), at rest otherwise."""

    @abstractmethod
    def state(self) -> np.ndarray:
        """The current state (nx,)."""

    @abstractmethod
    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        """Hold ``u`` (nu,) for ``period`` seconds; return the state reached."""

    def close(self) -> None:
        """Release simulator resources."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def substeps_for(period: float, physics_dt: float) -> int:
    """The integer number of physics steps in one hold period; error if it does not divide."""
    n = round(period / physics_dt)
    if n < 1 or abs(n * physics_dt - period) > 1e-9 * max(1.0, period):
        raise ValueError(f"control period {period} s is not a multiple of physics step {physics_dt} s")
    return n
