"""Pilot populations: sampling pilots from anthropometry and stated scatters (`sampling`)
and their BDFT envelopes over tasks on Dask (`envelopes`).
"""
__all__: list = []
