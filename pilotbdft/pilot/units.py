"""Units of the pilot data file: accepted spellings, kinds of quantity, factors to SI."""
from __future__ import annotations

import math
import re
from typing import Any

from pilotbdft.pilot.schema import POSTURE_ANGLES, PilotDataError

__all__ = ["si_unit", "unit_factor", "canonical_unit", "KIND"]

# kind -> {canonical unit: factor to SI}; the first unit of each kind is the SI one.
_UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "mass": {"kg": 1.0, "g": 1e-3},
    "angle": {"rad": 1.0, "deg": math.pi / 180},
    "force": {"N": 1.0},
    "lin_stiffness": {"N/m": 1.0},
    "lin_damping": {"N*s/m": 1.0},
    "rot_stiffness": {"N*m/rad": 1.0, "N*m/deg": 180 / math.pi},
    "rot_damping": {"N*m*s/rad": 1.0, "N*m*s/deg": 180 / math.pi},
    "inertia": {"kg*m^2": 1.0},
    "acceleration": {"m/s^2": 1.0},
    "dimensionless": {"1": 1.0},
}
_ALIASES = {
    "meter": "m", "metre": "m", "meters": "m", "metres": "m", "gram": "g",
    "degree": "deg", "degrees": "deg", "radian": "rad", "radians": "rad", "newton": "N",
    "Nm/rad": "N*m/rad", "Nm/deg": "N*m/deg", "Nms/rad": "N*m*s/rad", "Nms/deg": "N*m*s/deg",
    "Ns/m": "N*s/m", "kg*m2": "kg*m^2", "kgm^2": "kg*m^2", "m/s2": "m/s^2", "m*s^-2": "m/s^2",
    "-": "1", "": "1", "none": "1",
}
# key name -> kind of quantity (used for checking units and for SI overrides).
KIND = {
    **{k: "mass" for k in ("mass", "lever_mass", "grip_mass")},
    **{k: "length" for k in ("com", "com_in_forearm", "position_in_parent", "position_in_child",
                             "pivot", "length", "lever_radius", "origin", "insertion", "l0",
                             "tendon_slack")},
    **{k: "angle" for k in (*POSTURE_ANGLES, "pennation")},
    "inertia": "inertia", "stiffness": "rot_stiffness", "damping": "rot_damping",
    "force_gradient": "lin_stiffness", "damping_ratio": "dimensionless",
    "pivot_stiffness": "lin_stiffness", "pivot_damping": "lin_damping", "f0": "force",
    "gravity": "acceleration",
}


def canonical_unit(unit: str) -> str:
    """Normalise spellings such as 'N·m/rad', 'N m/rad', 'kg m²' to the table's form."""
    u = unit.strip().replace("·", "*").replace("²", "^2").replace("**", "^").replace(".", "*")
    u = re.sub(r"\s+", "*", u)
    return _ALIASES.get(u, _ALIASES.get(u.lower(), u))


def unit_factor(unit: Any, kind: str, key: str) -> float:
    """Factor from `unit` to SI for a quantity of `kind`; PilotDataError naming `key` if wrong."""
    if not isinstance(unit, str):
        raise PilotDataError(key, f"unit must be a string, got {unit!r}")
    table = _UNITS[kind]
    u = canonical_unit(unit)
    if u not in table:
        raise PilotDataError(key, f"wrong unit {unit!r} for a {kind.replace('_', ' ')} "
                                  f"(expected one of {', '.join(table)})")
    return table[u]


def si_unit(key_name: str) -> str:
    """The SI unit the loader uses for a key name (e.g. 'stiffness' -> 'N*m/rad')."""
    return next(iter(_UNITS[KIND[key_name]]))

