"""The reflex clips of eq. (57): their arguments, slopes and the linear pieces around them.

a_i = clip(u_i, 0, 1), u_i = a0_i + kp x_i + kv v_i. Near an equilibrium each clip enters
the linearised rates as g_i clip'(u_i) c_i^T dx, with c_i the gradient of its argument
(`argument_gradients`) and g_i the rates' response to its activation (`activation_columns`).
"""
from __future__ import annotations

import numpy as np

from pilotbdft.physiology.hill import VMAX

__all__ = ["KINK_TOL", "KINK_STEP", "reflex_arguments", "clip_slopes", "argument_gradients",
           "activation_columns"]

# activation units. Optimised activations at a bound are exactly 0 (bounded optimiser); a
# muscle within 1e-6 of a bound has a reflex swing kp x hundreds of times larger at the
# smallest amplitude the tools sweep (0.1 m/s^2), so it behaves as on the kink there.
KINK_TOL = 1e-6
# activation units: how far inside or outside a bound the Jacobians of a clip are evaluated
# (slope 1 or slope 0); the slope-1 point carries this much activation (~1e-9 relative)
KINK_STEP = 1e-9


def reflex_arguments(pm, x, p) -> np.ndarray:
    """The argument a0 + kp x + kv v of every muscle's clip (eq. 57) at state x (with a
    reflex delay in Pade form, the delayed argument the clip reads).

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x, p : ndarray
        State and parameter vectors.

    Returns
    -------
    ndarray
        One argument per muscle (activation units); empty for a model without muscles.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> eq = pm.equations()
    >>> p = eq.param_vector({"a0": [0.05] * 16})
    >>> x = eq.state_vector(pm.initial_state(0.0))
    >>> reflex_arguments(pm, x, p).shape
    (16,)
    """
    if not pm.muscles:
        return np.zeros(0)
    from pilotbdft.analysis.operating import _rates
    eq = pm.equations()
    x, p = np.asarray(x, float), np.asarray(p, float)
    rates = np.array(_rates(eq)(x, p)).ravel()
    a0, l_op = p[eq.param_slices["a0"]], p[eq.param_slices["l_op"]]
    kp, kv = float(p[eq.param_slices["kp"]][0]), float(p[eq.param_slices["kv"]][0])
    out = np.empty(len(pm.muscles))
    for i, mu in enumerate(pm.muscles):
        sl = eq.state_slices[mu["PE"].name]
        q, qdot = x[sl], rates[sl]
        length = np.linalg.norm(q)
        out[i] = a0[i] + kp * (length - l_op[i]) / mu["l_norm"] + kv * (q @ qdot / length) / VMAX
    return pm.pade_arguments(x, a0, out) if hasattr(pm, "pade_arguments") else out


def clip_slopes(arguments, tol=KINK_TOL) -> np.ndarray:
    """The clip slope the rule gives each muscle: 1 inside (0, 1), 1/2 within `tol` of a
    bound (on the kink), 0 clipped beyond it.

    Parameters
    ----------
    arguments : array_like
        Clip arguments (`reflex_arguments`).
    tol : float
        Half-width of the kink band (activation units).

    Returns
    -------
    ndarray
        Slopes, one per muscle.

    Examples
    --------
    >>> clip_slopes([0.0, 1e-12, -1e-12, 0.3, -0.2, 1.0])
    array([0.5, 0.5, 0.5, 1. , 0. , 0.5])
    """
    s = np.asarray(arguments, float)
    on_kink = (np.abs(s) <= tol) | (np.abs(s - 1.0) <= tol)
    return np.where(on_kink, 0.5, np.where((s > 0) & (s < 1), 1.0, 0.0))


def argument_gradients(pm, x, p, index, idx) -> np.ndarray:
    """d(clip argument)/dx of some muscles, by central differences of step 1e-7 (relative
    where a state exceeds 1 in magnitude); the argument is smooth: a length and a
    lengthening speed.

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x, p : ndarray
        State and parameter vectors.
    index : ndarray of int
        The muscles.
    idx : ndarray of int
        The states to differentiate along (the others get 0).

    Returns
    -------
    ndarray
        (len(index), len(x)).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> eq = pm.equations()
    >>> x = eq.state_vector(pm.initial_state(0.0))
    >>> p = eq.param_vector({"kp": 1.0, "a0": [0.05] * 16})
    >>> argument_gradients(pm, x, p, np.arange(2), np.arange(x.size)).shape
    (2, 104)
    """
    C = np.zeros((index.size, x.size))
    for k in idx:
        h = 1e-7 * max(1.0, abs(x[k]))
        e = np.zeros(x.size)
        e[k] = h
        C[:, k] = (reflex_arguments(pm, x + e, p)[index] - reflex_arguments(pm, x - e, p)[index]) / (2 * h)
    return C


def activation_columns(pm, x, p, idx, index=None) -> np.ndarray:
    """g_i = d(rates)/d(a_i) of muscles, along the states `idx`: d(rates)/d(a0_i)
    evaluated where muscle i's argument lies just inside (0, 1), so its clip passes it.

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x, p : ndarray
        State and parameter vectors.
    idx : ndarray of int
        The states (rows) to keep.
    index : ndarray of int, optional
        The muscles (default all).

    Returns
    -------
    ndarray
        (len(idx), number of muscles asked for).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> eq = pm.equations()
    >>> x = eq.state_vector(pm.initial_state(0.0))
    >>> activation_columns(pm, x, eq.param_vector({"a0": [0.05] * 16}), np.arange(x.size)).shape
    (104, 16)
    """
    from pilotbdft.analysis.operating import _rates
    eq = pm.equations()
    sl = eq.param_slices["a0"]
    args = reflex_arguments(pm, x, p)
    index = np.arange(len(pm.muscles)) if index is None else np.asarray(index)
    G = np.zeros((len(idx), index.size))
    for j, i in enumerate(index):
        q = np.array(p, float)
        if not 0.0 < args[i] < 1.0:   # on or beyond a bound: just inside it
            q[sl.start + i] += (KINK_STEP if args[i] <= 0.0 else 1.0 - KINK_STEP) - args[i]
        G[:, j] = np.array(_rates(eq, "jac")(x, q)[1])[idx, sl.start + i]
    return G
