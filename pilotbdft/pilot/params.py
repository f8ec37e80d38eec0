"""The pilot data: one import for the data model, its reader and its kinematics.

`load_pilot` reads a TOML data file (see `reader`; `with_overrides` rebuilds a pilot
with changes, `input_data` gives its data back), the dataclasses live in `schema`, unit
handling in `units`, reference-posture kinematics and mass properties in `kinematics`.
`reflex_latency` reads the sourced stretch-reflex latency (data/reflex.toml).
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from pilotbdft.pilot.kinematics import (muscle_geometry_at_reference, rotation_x, rotation_y,
                                        rotation_z)
from pilotbdft.pilot.reader import input_data, load_pilot, load_pilot_data, with_overrides
from pilotbdft.pilot.schema import (BODIES, CHAIN, DEFAULT_PILOT_FILE, FRAMES, POSTURE_ANGLES,
                                    Body, Joint, Muscle, MuscleGeometry, PilotDataError,
                                    PilotParams, Posture, Stick)
from pilotbdft.pilot.units import si_unit

__all__ = [
    "DEFAULT_PILOT_FILE", "FRAMES", "BODIES", "CHAIN", "POSTURE_ANGLES", "PilotDataError", "Body",
    "Joint", "Stick", "Muscle", "Posture", "PilotParams", "MuscleGeometry", "load_pilot",
    "load_pilot_data", "with_overrides", "input_data",
    "muscle_geometry_at_reference", "rotation_x", "rotation_y", "rotation_z", "si_unit",
    "REFLEX_DATA_FILE", "reflex_latency",
]

REFLEX_DATA_FILE = Path(__file__).with_name("data") / "reflex.toml"
_TIME_UNITS = {"s": 1.0, "ms": 1e-3}


def reflex_latency(path: str | Path | None = None) -> float:
    """The short-latency (M1) stretch-reflex latency of the arm muscles, in seconds, from
    the reflex data file (its unit and source checked; PilotDataError otherwise).

    Parameters
    ----------
    path : str or Path, optional
        A reflex data file (default `REFLEX_DATA_FILE`).

    Returns
    -------
    float
        The latency (s), e.g. for ``ModelOptions(reflex_delay=...)``.

    Examples
    --------
    >>> reflex_latency()
    0.025
    """
    path = Path(path) if path is not None else REFLEX_DATA_FILE
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    key = "reflex.short_latency"
    node = raw.get("reflex", {}).get("short_latency")
    if not isinstance(node, dict) or not {"value", "unit", "source"} <= set(node):
        raise PilotDataError(key, "expected an inline table { value, unit, source }")
    if node["unit"] not in _TIME_UNITS:
        raise PilotDataError(key, f"unit must be one of {sorted(_TIME_UNITS)}, got {node['unit']!r}")
    ids = [w for w in str(node["source"]).replace(":", " ").split() if w in raw.get("sources", {})]
    if not ids and not str(node["source"]).startswith("assumption:"):
        raise PilotDataError(key, "source cites no id of [sources]")
    value = float(node["value"]) * _TIME_UNITS[node["unit"]]
    if not value >= 0:
        raise PilotDataError(key, f"must be >= 0 s, got {value}")
    return round(value, 12)
