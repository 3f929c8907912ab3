"""Which coordinates a GP reads and which states it predicts."""

from __future__ import annotations

from pipeline.errors import ConfigError
from pipeline.systems.base import Coordinates

PLANAR = ("X", "Y", "theta", "v")  # position, heading and speed: X, Y follow from theta and v


def output_layout(coords: Coordinates, names) -> tuple[list[int], tuple[int, int, int, int] | None]:
    """State indices the GP learns (``names``; None = all) and the planar-kinematics indices
    (X, Y, θ, v) when X and Y are left out."""
    if names is None:
        return list(range(coords.nx)), None
    states = list(coords.state_names)
    unknown = [n for n in names if n not in states]
    if unknown:
        raise ConfigError(f"gp_outputs {unknown} are not states of this system ({states})")
    left_out = sorted(set(states) - set(names))
    if not left_out:
        return [states.index(n) for n in names], None
    if left_out != ["X", "Y"] or not all(n in states for n in PLANAR) or not {"theta", "v"} <= set(names):
        raise ConfigError(f"gp_outputs leave out {left_out}: only X, Y may be left out (propagated "
                          "kinematically from the learned theta and v)")
    return [states.index(n) for n in names], tuple(states.index(n) for n in PLANAR)


def input_index(coords: Coordinates, names) -> list[int]:
    """Positions in [x; u] of the named GP input coordinates."""
    all_names = list(coords.state_names) + list(coords.input_names)
    unknown = [n for n in names if n not in all_names]
    if unknown:
        raise ConfigError(f"gp_inputs {unknown} are not coordinates of this system ({all_names})")
    return [all_names.index(n) for n in names]
