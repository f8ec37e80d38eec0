"""Pilot arm + cyclic stick assembly, driven by data files in pilot/data/."""
