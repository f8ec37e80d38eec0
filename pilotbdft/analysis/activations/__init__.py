"""The muscle activations of eq. (59): the cost over a forward simulation, its options and
its CasADi graph (`options`, `graph`), and the optimisers (`optimize`).
"""
__all__: list = []
