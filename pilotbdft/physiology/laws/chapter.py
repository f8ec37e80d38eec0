"""The chapter's Hill-type muscle law, eqs. (38)-(40) (after Pennestri et al. 2007).

    f1(x) = exp(-40 (x - 0.95)^4 + (x - 0.95)^2)          active force-length
    f2(v) = 1.6 (1 - exp(-1.1/(1 - v)^4 + 0.1/(1 - v)^2))  force-velocity (v > 0 lengthening)
    f3(x) = 1.3 atan(0.1 (x - 0.22)^10)                    passive force-length

f2 is singular at v = 1, where it reaches its limit 1.6 (maximum eccentric force). It is
evaluated at min(v, V_CLAMP); at V_CLAMP = 0.9 the exponent is about -1.1e4, so f2 already
equals 1.6 to machine precision and the clamp changes no value, only removes the pole.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.physiology._backend import array_module as _lib
from pilotbdft.physiology.laws import MuscleLaw, register_law

__all__ = ["f1", "f2", "f3", "V_CLAMP", "LAW"]

V_CLAMP = 0.9     # f2 is evaluated at min(v, V_CLAMP); see module docstring


def f1(x):
    """Active force-length curve, eq. (40)."""
    lib = _lib(x)
    d = x - 0.95
    return lib.exp(-40 * d ** 4 + d ** 2)


def f2(v):
    """Force-velocity curve, eq. (40), evaluated at min(v, V_CLAMP)."""
    lib = _lib(v)
    vs = lib.fmin(v, V_CLAMP) if lib is ca else np.minimum(v, V_CLAMP)
    w = 1 - vs
    return 1.6 * (1 - lib.exp(-1.1 / w ** 4 + 0.1 / w ** 2))


def f3(x):
    """Passive force-length curve, eq. (40)."""
    lib = _lib(x)
    return 1.3 * lib.arctan(0.1 * (x - 0.22) ** 10) if lib is np else 1.3 * ca.atan(0.1 * (x - 0.22) ** 10)


LAW = register_law(MuscleLaw("chapter", f1, f2, f3, "eqs. (38)-(40) of the chapter "
                                                  "(Pennestri et al. 2007)"))
