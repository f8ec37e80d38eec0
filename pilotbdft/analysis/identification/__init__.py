"""Identification of the neuromuscular setting from a measured BDFT: the measured data
(`measured`) and the fit of (kp, alpha) with its intervals (`fit`).
"""
__all__: list = []
