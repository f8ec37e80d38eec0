"""Which array library an expression belongs to: CasADi for symbols, NumPy otherwise."""
import casadi as ca
import numpy as np


def array_module(x):
    """`ca` for CasADi SX/MX/DM, `np` for numbers and arrays."""
    return ca if isinstance(x, (ca.SX, ca.MX, ca.DM)) else np
