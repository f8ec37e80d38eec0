"""Vehicle models as data for pilot-vehicle coupling (depends on numpy/scipy/control only):
the stick angle -> specific-force-at-the-pilot transfer of a rotorcraft, from a state-space
file, a transfer function in TOML or a parametric hover roll-flap model."""
from pilotbdft.vehicle.model import (OUTPUTS, Vehicle, VehicleError, example_vehicle_path,
                                     load_vehicle, vehicle_from_parameters)
from pilotbdft.vehicle.rotorcraft import (PARAMETERS, ControlLag, PilotStation, RollDerivatives,
                                          StickGearing, gearing_deg_per_rad, rotorcraft_roll,
                                          rotorcraft_roll_from_parameters)
from pilotbdft.vehicle.ssfile import load_statespace, save_statespace

__all__ = ["OUTPUTS", "PARAMETERS", "Vehicle", "VehicleError", "example_vehicle_path",
           "gearing_deg_per_rad", "load_statespace", "load_vehicle", "rotorcraft_roll",
           "rotorcraft_roll_from_parameters", "RollDerivatives", "PilotStation", "StickGearing",
           "ControlLag",
           "save_statespace", "vehicle_from_parameters"]
