"""Vehicle models as data for pilot-vehicle coupling (depends on numpy/scipy/control only):
the stick angle -> specific-force-at-the-pilot transfer of a rotorcraft, from a state-space
file, a transfer function in TOML or a parametric hover roll-flap model; and the excitation
axes, the directions of the airframe acceleration at the pilot (`excitation`). Names are
imported on first use, so a BDFT sweep that needs only the axes does not import
python-control."""
from pilotbdft._lazy import lazy_exports

__getattr__, __all__ = lazy_exports("pilotbdft.vehicle", {
    **dict.fromkeys(["OUTPUTS", "Vehicle", "VehicleError", "example_vehicle_path", "load_vehicle",
                     "vehicle_from_parameters"], "model"),
    **dict.fromkeys(["PARAMETERS", "ControlLag", "PilotStation", "RollDerivatives",
                     "StickGearing", "gearing_deg_per_rad", "rotorcraft_roll",
                     "rotorcraft_roll_from_parameters"], "rotorcraft"),
    **dict.fromkeys(["load_statespace", "save_statespace"], "ssfile"),
    **dict.fromkeys(["Axis", "register_axis", "get_axis", "axis_names"], "excitation"),
})
