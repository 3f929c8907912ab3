"""Analytic system models: a ``ControlSystem`` subclass named by its import path in config."""

from __future__ import annotations

from collections.abc import Mapping

from pipeline.errors import ConfigError
from pipeline.plugins import locate
from pipeline.systems.base import ControlSystem, Coordinates, wrap_angle
from pipeline.systems.pendulum import Pendulum
from pipeline.systems.segway import Segway


def make_system(model: str, params: Mapping[str, float], key: str = "system.model") -> ControlSystem:
    """Build the analytic model class at import path ``model`` from its physical parameters."""
    cls = locate(model, key, ControlSystem)
    try:
        return cls(**dict(params))
    except TypeError as exc:
        raise ConfigError(f"{key}: '{model}': bad parameters {sorted(params)}: {exc}") from None


__all__ = ["ControlSystem", "Coordinates", "Pendulum", "Segway", "make_system", "wrap_angle"]


def system_coordinates(model: str | None, params: Mapping[str, float], states, inputs, angle_states,
                       key: str = "system") -> tuple[Coordinates, ControlSystem | None]:
    """The system's coordinates and its analytic model (None without one).

    With a model the coordinates are the model's; ``states`` / ``inputs`` / ``angle_states``, if
    given, must equal them. Without one, ``states`` and ``inputs`` are required.
    """
    given = {"states": states, "inputs": inputs, "angle_states": angle_states}
    if model is None:
        for name in ("states", "inputs"):
            if not given[name]:
                raise ConfigError(f"{key}.{name}: is needed when {key}.model is null (a robot known only "
                                  "from its logs names its coordinates)")
        coords = Coordinates(tuple(states), tuple(inputs), tuple(angle_states or ()))
        for name, values in (("states", coords.state_names), ("inputs", coords.input_names)):
            if len(set(values)) != len(values):
                raise ConfigError(f"{key}.{name}: repeats a name: {list(values)}")
        unknown = [a for a in coords.angle_states if a not in coords.state_names]
        if unknown:
            raise ConfigError(f"{key}.angle_states: {unknown} are not among {key}.states")
        if set(coords.state_names) & set(coords.input_names):
            raise ConfigError(f"{key}.inputs: share names with {key}.states")
        return coords, None
    system = make_system(model, params, f"{key}.model")
    coords = system.coordinates
    for name, values in (("states", coords.state_names), ("inputs", coords.input_names),
                         ("angle_states", coords.angle_states)):
        if given[name] is not None and tuple(given[name]) != values:
            raise ConfigError(f"{key}.{name}: {list(given[name])} are not the model's ({list(values)})")
    return coords, system
