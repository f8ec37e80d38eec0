"""The chapter's Hill-type muscle law, eqs. (37)-(40), and its curves.

    F = f0 (f1(x) f2(v) a + f3(x)),   x = l / l_norm,   v = l' / vmax

    f1(x) = exp(-40 (x - 0.95)^4 + (x - 0.95)^2)          active force-length
    f2(v) = 1.6 (1 - exp(-1.1/(1 - v)^4 + 0.1/(1 - v)^2))  force-velocity (v > 0 lengthening)
    f3(x) = 1.3 atan(0.1 (x - 0.22)^10)                    passive force-length

f2 is singular at v = 1, where it reaches its limit 1.6 (maximum eccentric force). It is
evaluated at min(v, V_CLAMP); at V_CLAMP = 0.9 the exponent is about -1.1e4, so f2 already
equals 1.6 to machine precision and the clamp changes no value, only removes the pole.
All functions accept numbers, NumPy arrays or CasADi expressions.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

VMAX = 2.5        # m/s, muscle-independent maximum contraction velocity (Pennestri 2007)
V_CLAMP = 0.9     # f2 is evaluated at min(v, V_CLAMP); see module docstring


def _lib(x):
    return ca if isinstance(x, (ca.SX, ca.MX, ca.DM)) else np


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


def hill_force(x, v, a, f0=1.0):
    """Total muscle tension (N), positive pulling the attachment points together."""
    return f0 * (f1(x) * f2(v) * a + f3(x))


def clip(value, lo=0.0, hi=1.0, smooth: float | None = None):
    """Hard clip (the chapter's rule), or a smooth one (softplus width `smooth`) for
    gradient-based optimisation."""
    lib = _lib(value)
    if smooth is None:
        return lib.fmin(lib.fmax(value, lo), hi) if lib is ca else np.clip(value, lo, hi)
    s = float(smooth)
    if lib is ca:  # overflow-free softplus: max(z, 0) + s log(1 + exp(-|z|/s))
        softplus = lambda z: ca.fmax(z, 0) + s * ca.log1p(ca.exp(-ca.fabs(z) / s))
    else:
        softplus = lambda z: s * np.logaddexp(0, z / s)
    return lo + softplus(value - lo) - softplus(value - hi)


def reflex_activation(a0, stretch, v, kp, kv, smooth=None):
    """Reflex (CNS) law, eqs. (56)-(57): a = clip(a0 + kp x + kv v, 0, 1). The caller
    chooses what x is: the stretch from the held posture (l - l_op)/l_norm by default, from
    the reference posture, or the literal normalised length l/l_norm (see
    `pilotbdft.pilot.assembly.REFLEX_REFERENCES`)."""
    return clip(a0 + kp * stretch + kv * v, 0.0, 1.0, smooth)
