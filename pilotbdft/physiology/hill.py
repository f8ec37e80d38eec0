"""Activation helpers of the Hill-type muscle: the clip of eq. (57) and the reflex (CNS)
law, eqs. (56)-(57). The force law itself (eqs. 38-40 or another) is a `laws.MuscleLaw`.
All functions accept numbers, NumPy arrays or CasADi expressions."""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.physiology._backend import array_module as _lib

VMAX = 2.5        # m/s, muscle-independent maximum contraction velocity (Pennestri 2007)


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
