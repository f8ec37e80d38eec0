"""Pilot arm + cyclic stick assembly, driven by data files in pilot/data/.

`params` is the data model and its reader; `assembly.build_pilot_model` builds the bond
graph from it."""
from pilotbdft.pilot.params import PilotDataError, PilotParams, load_pilot

__all__ = ["PilotDataError", "PilotParams", "load_pilot"]
