"""The pilot-vehicle loop (rotorcraft-pilot coupling, PAO): the margins of the linear loop
(`margins`), the nonlinear pilot coupled to a vehicle in one simulation (`coupled`), the
describing function and limit cycles (`describing`) and margins over a population
(`distribution`).
"""
__all__: list = []
