"""Input/output: self-describing writers (netCDF, CSV) and model interchange.

Lower layers never import this package; it imports them.
"""
