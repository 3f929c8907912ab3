"""Analytic system models, looked up by name."""

from __future__ import annotations

from collections.abc import Mapping

from pipeline.errors import ConfigError
from pipeline.systems.base import ControlSystem, wrap_angle
from pipeline.systems.pendulum import Pendulum
from pipeline.systems.segway import Segway

SYSTEMS: dict[str, type[ControlSystem]] = {"pendulum": Pendulum, "segway": Segway}


def make_system(model: str, params: Mapping[str, float]) -> ControlSystem:
    """Build the analytic model ``model`` from its physical parameters."""
    if model not in SYSTEMS:
        raise ConfigError(f"unknown system model '{model}' (known: {', '.join(sorted(SYSTEMS))})")
    try:
        return SYSTEMS[model](**dict(params))
    except TypeError as exc:
        raise ConfigError(f"system model '{model}': bad parameters {sorted(params)}: {exc}") from None


__all__ = ["ControlSystem", "Pendulum", "Segway", "SYSTEMS", "make_system", "wrap_angle"]
