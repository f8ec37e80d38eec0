"""The linear pilot: the modal split and frequency response of a Jacobian (`modal`), the
linearisation by rule at the static equilibrium that every linear tool uses (`pilot`), and
the pilot as a python-control state-space model with its reductions (`statespace`).
"""
__all__: list = []
