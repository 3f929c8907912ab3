"""Wrappers that turn a simulated plant into a less ideal "digital twin" of the hardware.

``NoisySensor`` models state estimation error: every reading is y = x + ε, ε ~ N(0, diag(σ²)),
independent across readings and coordinates (σ in the state's own units: m, rad, m/s, rad/s).
The dynamics are untouched: the plant evolves on the true state x, whatever was read.
"""

from __future__ import annotations

import numpy as np

from pipeline.plants.base import Plant


class NoisySensor(Plant):
    """``plant`` read through Gaussian noise of per-coordinate std ``noise_std`` (scalar or (nx,)).

    state() and step() return x + ε with fresh ε drawn from ``rng`` (a numpy Generator the caller
    seeds: a fixed seed gives the same readings); true_state() returns x itself. reset() and
    close() pass through; any other attribute (push, body_touches_ground, physics_dt, ...) is the
    wrapped plant's.
    """

    def __init__(self, plant: Plant, noise_std, rng: np.random.Generator):
        self.plant = plant
        self.nx, self.nu = plant.nx, plant.nu
        std = np.asarray(noise_std, dtype=np.float64)
        self.noise_std = np.broadcast_to(std, (self.nx,)).copy()
        if np.any(self.noise_std < 0) or not np.all(np.isfinite(self.noise_std)):
            raise ValueError(f"noise_std must be finite and ≥ 0, got {noise_std}")
        self.rng = rng

    def _read(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) + self.noise_std * self.rng.standard_normal(self.nx)

    def reset(self, x: np.ndarray) -> None:
        self.plant.reset(x)

    def state(self) -> np.ndarray:
        """A noisy reading x + ε of the current state (nx,)."""
        return self._read(self.plant.state())

    def true_state(self) -> np.ndarray:
        """The noise-free state x (nx,); draws no noise."""
        return self.plant.state()

    def step(self, u: np.ndarray, period: float) -> np.ndarray:
        """Hold ``u`` for ``period`` seconds on the true plant; a noisy reading of the state reached."""
        return self._read(self.plant.step(u, period))

    def close(self) -> None:
        self.plant.close()

    def __getattr__(self, name: str):
        # only reached for names the wrapper lacks; guard against lookups before __init__ ran
        if name == "plant":
            raise AttributeError(name)
        return getattr(self.plant, name)
