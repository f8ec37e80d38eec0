"""The pilot data: one import for the data model, its reader and its kinematics.

`load_pilot` reads a TOML data file (see `reader`), the dataclasses live in `schema`, unit
handling in `units`, reference-posture kinematics and mass properties in `kinematics`.
"""
from __future__ import annotations

from pilotbdft.pilot.kinematics import (muscle_geometry_at_reference, rotation_x, rotation_y,
                                        rotation_z)
from pilotbdft.pilot.reader import load_pilot, load_pilot_data
from pilotbdft.pilot.schema import (BODIES, CHAIN, DEFAULT_PILOT_FILE, FRAMES, POSTURE_ANGLES,
                                    Body, Joint, Muscle, MuscleGeometry, PilotDataError,
                                    PilotParams, Posture, Stick)
from pilotbdft.pilot.units import si_unit

__all__ = [
    "DEFAULT_PILOT_FILE", "FRAMES", "BODIES", "CHAIN", "POSTURE_ANGLES", "PilotDataError", "Body",
    "Joint", "Stick", "Muscle", "Posture", "PilotParams", "MuscleGeometry", "load_pilot",
    "load_pilot_data",
    "muscle_geometry_at_reference", "rotation_x", "rotation_y", "rotation_z", "si_unit",
]
