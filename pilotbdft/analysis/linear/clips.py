"""The reflex clips of eq. (57): their arguments, slopes and the linear pieces around them.

a_i = clip(u_i, 0, 1), u_i = a0_i + kp x_i + kv v_i. Near an equilibrium each clip enters
the linearised rates as g_i clip'(u_i) c_i^T dx, with c_i the gradient of its argument and
g_i the rates' response to its activation: `ClipLinearisation` holds the arguments at one
operating point and gives both factors (`gradients`, `columns`) for some states and
muscles.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pilotbdft.physiology.hill import VMAX

__all__ = ["KINK_TOL", "KINK_STEP", "ClipLinearisation", "clip_slopes"]

# activation units. Optimised activations at a bound are exactly 0 (bounded optimiser); a
# muscle within 1e-6 of a bound has a reflex swing kp x hundreds of times larger at the
# smallest amplitude the tools sweep (0.1 m/s^2), so it behaves as on the kink there.
KINK_TOL = 1e-6
# activation units: how far inside or outside a bound the Jacobians of a clip are evaluated
# (slope 1 or slope 0); the slope-1 point carries this much activation (~1e-9 relative)
KINK_STEP = 1e-9


def _arguments(pm, x, p) -> np.ndarray:
    """The clip arguments a0 + kp x + kv v at (x, p), as read by the clip (delayed in Pade
    form where the model has a reflex delay); `ClipLinearisation.arguments`."""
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
        Clip arguments (`ClipLinearisation.arguments`).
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


@dataclass(frozen=True, eq=False)
class ClipLinearisation:
    """The reflex clips linearised at one point (x, p): every muscle's clip argument, its
    slope, and the two factors g_i and c_i of its term g_i clip'(u_i) c_i^T in the rates'
    Jacobian, restricted to some states and some muscles.

    Built once per point; x, p and every array it gives are read-only, and the factors
    are computed on first use.

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x : ndarray
        State vector of the point.
    p : ndarray
        Parameter vector of the point (alpha, kp, kv, a0, l_op, ...).
    states : array_like of int, optional
        The states kept: the rows of `columns`, the columns of `gradients` (default all).
    muscles : array_like of int, optional
        The muscles of `columns` and `gradients` (default all).

    Attributes
    ----------
    arguments : ndarray
        The argument a0 + kp x + kv v of every muscle's clip (eq. 57), activation units;
        with a reflex delay in Pade form, the delayed argument the clip reads. Empty for a
        model without muscles.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> eq = pm.equations()
    >>> x = eq.state_vector(pm.initial_state(0.0))
    >>> p = eq.param_vector({"kp": 1.0, "a0": [0.05] * 16})
    >>> clips = ClipLinearisation(pm, x, p, muscles=[0, 1])
    >>> clips.arguments.shape, clips.slopes()[:3]
    ((16,), array([1., 1., 1.]))
    >>> clips.columns.shape, clips.gradients.shape
    ((104, 2), (2, 104))
    """
    pm: object
    x: np.ndarray = field(repr=False)
    p: np.ndarray = field(repr=False)
    states: np.ndarray | None = field(default=None, repr=False)
    muscles: np.ndarray | None = field(default=None, repr=False)
    arguments: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        x, p = np.array(self.x, float), np.array(self.p, float)
        states = np.arange(x.size) if self.states is None else np.array(self.states)
        n = len(self.pm.muscles)
        muscles = np.arange(n) if self.muscles is None else np.array(self.muscles)
        for name, v in (("x", x), ("p", p), ("states", states), ("muscles", muscles),
                        ("arguments", _arguments(self.pm, x, p))):
            object.__setattr__(self, name, _read_only(v))

    def slopes(self, tol=KINK_TOL) -> np.ndarray:
        """Each muscle's clip slope by the rule of `clip_slopes`.

        Parameters
        ----------
        tol : float
            Half-width of the kink band (activation units).

        Returns
        -------
        ndarray
            One slope per muscle: 1, 1/2 (on the kink) or 0.
        """
        return clip_slopes(self.arguments, tol)

    @cached_property
    def gradients(self) -> np.ndarray:
        """c_i = d(clip argument_i)/dx, (len(muscles), len(states)), by central differences
        of step 1e-7 (relative where a state exceeds 1 in magnitude); the argument is smooth:
        a length and a lengthening speed."""
        x, p, muscles = self.x, self.p, self.muscles
        C = np.zeros((muscles.size, self.states.size))
        for j, k in enumerate(self.states):
            h = 1e-7 * max(1.0, abs(x[k]))
            e = np.zeros(x.size)
            e[k] = h
            C[:, j] = (_arguments(self.pm, x + e, p)[muscles]
                       - _arguments(self.pm, x - e, p)[muscles]) / (2 * h)
        return _read_only(C)

    @cached_property
    def columns(self) -> np.ndarray:
        """g_i = d(rates)/d(a_i), (len(states), len(muscles)): d(rates)/d(a0_i) evaluated
        where muscle i's argument lies just inside (0, 1) (`KINK_STEP` inside a bound it is
        on or beyond), so its clip passes it."""
        from pilotbdft.analysis.operating import _rates
        eq = self.pm.equations()
        sl = eq.param_slices["a0"]
        args = self.arguments
        G = np.zeros((self.states.size, self.muscles.size))
        for j, i in enumerate(self.muscles):
            q = np.array(self.p, float)
            if not 0.0 < args[i] < 1.0:   # on or beyond a bound: just inside it
                q[sl.start + i] += (KINK_STEP if args[i] <= 0.0 else 1.0 - KINK_STEP) - args[i]
            G[:, j] = np.array(_rates(eq, "jac")(self.x, q)[1])[self.states, sl.start + i]
        return _read_only(G)


def _read_only(a) -> np.ndarray:
    a.flags.writeable = False
    return a
