"""Periodic steady states of the forced pilot: harmonic balance on the model's invariant
leaf (`periodic`, with its coupled step, pins, sampling, the full model behind the solved
states and its tolerances), time marching (`marching`) and the sweeps that run settings
through either (`sweep`).
"""
__all__: list = []
