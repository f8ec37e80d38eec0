"""Describing functions of the reflex clips, and the slopes of muscles on the kink.

Near the equilibrium the pilot is linear except for its clips a_i = clip(u_i, 0, 1) (eq. 57),
each entering the rates as g_i a_i with argument u_i = u_i0 + c_i^T dx (`clips`). Under a
sinusoidal cockpit acceleration of amplitude A each clipped wave has a mean, which moves the
posture, which moves every clip argument's mean m_i; each clip then passes the fundamental
N1(u_i0 + m_i, |U_i|) of its argument's swing U_i (the dual-input describing function).
`describing_slopes` solves the means and the fundamentals together:

    m = H0 (N0(u0 + m, |U|) - clip(u0))         H0 = c^T A0^-1 g, the static response
    U = A Ud(jw) + Uw(jw) diag(N1(u0 + m, |U|)) U the linear response at w

A0 being the Jacobian with these clips taken out. For clips sitting on a bound (u0 = 0 or 1)
every term scales with A, so the slopes do not depend on the amplitude: they are the
nonlinear pilot's limit of vanishing amplitude, up to the clips' higher harmonics fed back
through the arm. Without a mean shift (H0 = 0) such a slope is 1/2, the fundamental of
max(0, s sin wt) at any amplitude s. The slopes depend weakly on the frequency; the kink rule
takes them at `DESCRIBING_HZ`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize as so

from pilotbdft.analysis.linear.clips import KINK_STEP

__all__ = ["DESCRIBING_HZ", "clip_mean", "clip_fundamental", "saturation", "KinkedMuscles",
           "kinked_muscles", "ClipLoop", "describing_slopes"]

# Hz: in the band of the arm's lateral BDFT resonance; the slopes vary little with it
DESCRIBING_HZ = 2.0


def clip_mean(m, a):
    """Mean of max(0, m + a cos t) over a period.

    Parameters
    ----------
    m, a : array_like
        Bias and amplitude (a >= 0).

    Returns
    -------
    ndarray
        The mean.

    Examples
    --------
    >>> float(clip_mean(0.0, 1.0)) == 1 / np.pi
    True
    """
    m, a = np.asarray(m, float), np.asarray(a, float)
    r = m / np.maximum(a, 1e-300)
    rc = np.clip(r, -1.0, 1.0)
    inner = (m * (np.pi - np.arccos(rc)) + a * np.sqrt(1 - rc * rc)) / np.pi
    return np.where(r >= 1, m, np.where(r <= -1, 0.0, inner))


def clip_fundamental(m, a):
    """Fundamental gain of max(0, m + a cos t): its first cosine coefficient over a.

    Parameters
    ----------
    m, a : array_like
        Bias and amplitude (a >= 0; a = 0 gives the gain's limit, 1/2 at m = 0).

    Returns
    -------
    ndarray
        Gain in [0, 1].

    Examples
    --------
    >>> clip_fundamental([0.0, 2.0, -2.0], 1.0).tolist()
    [0.5, 1.0, 0.0]
    """
    m, a = np.asarray(m, float), np.asarray(a, float)
    r = np.clip(m / np.maximum(a, 1e-300), -1.0, 1.0)
    return (np.pi - np.arccos(r) + r * np.sqrt(1 - r * r)) / np.pi


def saturation(b, a) -> tuple:
    """Mean and fundamental gain of clip(b + a cos t, 0, 1) = max(0, .) - max(0, . - 1).

    Parameters
    ----------
    b, a : array_like
        Bias and amplitude (a >= 0).

    Returns
    -------
    tuple
        (mean, fundamental gain).

    Examples
    --------
    >>> mean, gain = saturation(0.5, 0.1)
    >>> float(mean), float(gain)
    (0.5, 1.0)
    """
    b = np.asarray(b, float)
    return (clip_mean(b, a) - clip_mean(b - 1.0, a),
            clip_fundamental(b, a) - clip_fundamental(b - 1.0, a))


@dataclass
class KinkedMuscles:
    """Parameter points that put kinked clips on either side of their bounds.

    Parameters
    ----------
    index : ndarray
        Muscle indices on the kink.
    bound : ndarray
        Each one's bound (0 or 1).
    clipped : ndarray
        Parameter vector with every kinked argument `KINK_STEP` beyond its bound (slope 0).
    each : tuple of ndarray
        One parameter vector per kinked muscle: that argument `KINK_STEP` inside (slope 1).

    Examples
    --------
    >>> k = KinkedMuscles(np.array([0]), np.zeros(1), np.zeros(3), (np.ones(3),))
    >>> len(k.each)
    1
    """
    index: np.ndarray
    bound: np.ndarray
    clipped: np.ndarray
    each: tuple


def kinked_muscles(eq, p, arguments, kinked) -> KinkedMuscles:
    """The parameter points of the muscles on the kink (a0 moved by their offsets).

    Parameters
    ----------
    eq : Equations
        The pilot's equations (for the a0 slice).
    p : ndarray
        Parameter vector at the operating point.
    arguments : ndarray
        Every muscle's clip argument there.
    kinked : ndarray of bool
        Which muscles are on the kink.

    Returns
    -------
    KinkedMuscles
        The points.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> eq = build_pilot_model().equations()
    >>> k = kinked_muscles(eq, eq.param_vector(), np.zeros(16), np.arange(16) < 2)
    >>> len(k.each), k.bound.tolist()
    (2, [0.0, 0.0])
    """
    index = np.nonzero(kinked)[0]
    sl = eq.param_slices["a0"]
    bound = np.where(np.abs(arguments[index] - 1.0) < np.abs(arguments[index]), 1.0, 0.0)
    outward = np.where(bound == 1.0, 1.0, -1.0)    # the clipped side of each bound

    def point(sides):   # sides: +1 clipped, -1 inside
        q = np.array(p, float)
        q[sl.start + index] += bound + sides * outward * KINK_STEP - arguments[index]
        return q
    each = tuple(point(np.where(np.arange(index.size) == j, -1.0, 1.0)) for j in range(index.size))
    return KinkedMuscles(index, bound, point(np.ones(index.size)), each)


@dataclass
class ClipLoop:
    """The linear pilot with some clips taken out, and those clips' pieces.

    Parameters
    ----------
    split : ModalSplit
        The Jacobian without those clips (`modal.modal_split`), along the feedback states.
    b : ndarray
        Input vector of a unit cockpit acceleration.
    G : ndarray
        The rates' response to each clip's activation (n, K).
    C : ndarray
        The gradients of the clips' arguments (K, n).
    bias : ndarray
        The clips' arguments at the equilibrium.

    Examples
    --------
    >>> from pilotbdft.analysis.linear.modal import modal_split
    >>> loop = ClipLoop(modal_split(-np.eye(1)), np.ones(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros(1))
    >>> loop.G.shape
    (1, 1)
    """
    split: object
    b: np.ndarray
    G: np.ndarray
    C: np.ndarray
    bias: np.ndarray


def _static_response(loop):
    """H0 = C A0^-1 G over the non-zero modes; None when a clip would drive a conserved
    direction of the arm (no static mean exists)."""
    sp = loop.split
    if np.linalg.norm(sp.P @ loop.G) > 1e-8 * max(np.linalg.norm(loop.G), 1e-300):
        return None
    lb = sp.left.conj().T @ loop.G
    return np.real(loop.C @ (sp.right @ (lb / -sp.eigvals[:, None])))


def describing_slopes(loop: ClipLoop, amplitude=1.0, freq_hz=DESCRIBING_HZ) -> tuple:
    """The clips' fundamental gains under a cockpit acceleration of the given amplitude,
    their means and fundamentals solved together (see the module docstring).

    Parameters
    ----------
    loop : ClipLoop
        The linear pilot without these clips, and the clips.
    amplitude : float
        Acceleration amplitude (m/s^2); irrelevant when every bias is on a bound.
    freq_hz : float
        Frequency of the describing function (Hz).

    Returns
    -------
    tuple
        (slopes in [0, 1], residual of the solve relative to the forced swing; nan when no
        static mean exists and every slope is that of the zero-mean clip).

    Examples
    --------
    >>> from pilotbdft.analysis.linear.modal import modal_split
    >>> loop = ClipLoop(modal_split(-np.eye(1)), np.ones(1), np.zeros((1, 1)), np.ones((1, 1)), np.zeros(1))
    >>> slopes, residual = describing_slopes(loop)
    >>> slopes.tolist()
    [0.5]
    """
    K, bias = loop.C.shape[0], np.asarray(loop.bias, float)
    s = 2j * np.pi * freq_hz
    Ud = amplitude * (loop.C @ loop.split.resolvent_apply(s, loop.b))
    Uw = loop.C @ loop.split.resolvent_apply(s, loop.G.astype(complex))
    H0 = _static_response(loop)
    if H0 is None:
        H0 = np.zeros((K, K))
    scale = max(np.max(np.abs(Ud)), 1e-300)
    rest = saturation(bias, 0.0)[0]

    def residual(z):   # unknowns in units of the forced swing
        m, U = z[:K] * scale, (z[K:2 * K] + 1j * z[2 * K:]) * scale
        mean, gain = saturation(bias + m, np.abs(U))
        r_fund = U - Ud - Uw @ (gain * U)
        return np.concatenate([m - H0 @ (mean - rest), r_fund.real, r_fund.imag]) / scale
    start = np.linalg.solve(np.eye(K) - Uw * saturation(bias, 0.0)[1], Ud) / scale
    z = so.fsolve(residual, np.concatenate([np.zeros(K), start.real, start.imag]), xtol=1e-12)
    m, U = z[:K] * scale, (z[K:2 * K] + 1j * z[2 * K:]) * scale
    res = float(np.max(np.abs(residual(z)))) if _static_response(loop) is not None else float("nan")
    return saturation(bias + m, np.abs(U))[1], res
