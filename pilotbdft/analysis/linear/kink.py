"""Muscles on the reflex kink: their clip slopes from the small-amplitude describing function.

A muscle whose clip argument u = a0 + kp x + kv v (eq. 57) sits on a bound of the clip has
no derivative there. Near the equilibrium the pilot is linear except for these one-sided
clips, each of the form g max(0, c^T dx) added to the rates (g: the rates' response to the
muscle's activation, c: the gradient of its argument; the upper bound has the same form with
the sign in g). Under a sinusoidal cockpit acceleration of amplitude A the clipped half-wave
has a mean, which moves the posture, which moves every clip argument's mean m_i; each clip's
fundamental is then N1(m_i / U_i) times its input (the dual-input describing function, U_i the
argument's amplitude). Solving the mean and the fundamental together (`describing_slopes`):

    m = H0 N0(m, |U|)                     mean arguments, H0 the static response c^T A0^-1 g
    U = Ud(jw) + Uw(jw) diag(N1(m, |U|)) U fundamental arguments

Every term is positively homogeneous of degree one in A, so the slopes N1 do not depend on
the amplitude: they are the nonlinear pilot's limit of vanishing amplitude, up to the clip's
higher harmonics fed back through the arm. They depend weakly on the frequency; the rule
takes them at `DESCRIBING_HZ`. With no mean shift (H0 = 0) every slope is 1/2, the
fundamental of max(0, s sin wt) at any amplitude s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize as so

__all__ = ["DESCRIBING_HZ", "KINK_STEP", "clip_mean", "clip_fundamental", "KinkedMuscles",
           "kinked_muscles", "couplings", "describing_slopes"]

# Hz: in the band of the arm's lateral BDFT resonance; the slopes vary little with it
DESCRIBING_HZ = 2.0
# activation units: how far either side of a bound the Jacobians are evaluated (slope 0 and
# slope 1 of the clip); the slope-1 point carries this much activation (~1e-9 relative)
KINK_STEP = 1e-9


def _ratio(m, a):
    a = np.maximum(np.asarray(a, float), 1e-300)
    return np.asarray(m, float) / a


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
    r = _ratio(m, a)
    rc = np.clip(r, -1.0, 1.0)
    inner = (m * (np.pi - np.arccos(rc)) + np.asarray(a) * np.sqrt(1 - rc * rc)) / np.pi
    return np.where(r >= 1, m, np.where(r <= -1, 0.0, inner))


def clip_fundamental(m, a):
    """Fundamental gain of max(0, m + a cos t): its first cosine coefficient divided by a.

    Parameters
    ----------
    m, a : array_like
        Bias and amplitude (a >= 0).

    Returns
    -------
    ndarray
        Gain in [0, 1]; 1/2 at zero bias.

    Examples
    --------
    >>> clip_fundamental([0.0, 2.0, -2.0], 1.0).tolist()
    [0.5, 1.0, 0.0]
    """
    r = np.clip(_ratio(m, a), -1.0, 1.0)
    return (np.pi - np.arccos(r) + r * np.sqrt(1 - r * r)) / np.pi


@dataclass
class KinkedMuscles:
    """The kinked muscles' parameter points and their one-sided clips (`kinked_muscles`).

    Parameters
    ----------
    index : ndarray
        Muscle indices on the kink.
    below : ndarray
        Parameter vector with every kinked argument `KINK_STEP` below its bound.
    each : tuple of ndarray
        One parameter vector per kinked muscle: that muscle's argument across its bound.
    upper : ndarray of bool
        Whether the kink is the clip's upper bound.

    Examples
    --------
    >>> k = KinkedMuscles(np.array([0]), np.zeros(3), (np.ones(3),), np.zeros(1, bool))
    >>> len(k.each)
    1
    """
    index: np.ndarray
    below: np.ndarray
    each: tuple
    upper: np.ndarray


def kinked_muscles(eq, p, arguments, kinked) -> KinkedMuscles:
    """Parameter points that put the kinked arguments on either side of their bounds.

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
        The points and offsets.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> eq = build_pilot_model().equations()
    >>> k = kinked_muscles(eq, eq.param_vector(), np.zeros(16), np.arange(16) < 2)
    >>> len(k.each), bool(k.upper.any())
    (2, False)
    """
    index = np.nonzero(kinked)[0]
    sl = eq.param_slices["a0"]
    upper = np.abs(arguments[index] - 1.0) < np.abs(arguments[index])
    bound = np.where(upper, 1.0, 0.0)
    offsets = arguments[index] - bound

    def point(sides):
        q = np.array(p, float)
        q[sl.start + index] += sides * KINK_STEP - offsets
        return q
    below = point(-np.ones(index.size))
    each = tuple(point(np.where(np.arange(index.size) == j, 1.0, -1.0)) for j in range(index.size))
    return KinkedMuscles(index, below, each, upper)


def couplings(A_below, A_each, C) -> np.ndarray:
    """The clips' couplings g_j, with A_j - A_below = g_j c_j^T.

    The change is of rank one because a muscle's activation enters the rates through one
    column of its own.

    Parameters
    ----------
    A_below : ndarray
        Jacobian with every kinked clip on its lower side.
    A_each : sequence of ndarray
        Jacobians with clip j alone across its bound.
    C : ndarray
        Argument gradients (K, n).

    Returns
    -------
    ndarray
        Couplings (n, K).

    Raises
    ------
    ValueError
        When a change is not of rank one along its gradient.

    Examples
    --------
    >>> couplings(np.zeros((2, 2)), [np.outer([1.0, 0.0], [0.0, 2.0])], np.array([[0.0, 2.0]]))
    array([[1.],
           [0.]])
    """
    G = np.empty((A_below.shape[0], len(A_each)))
    for j, Aj in enumerate(A_each):
        D = Aj - A_below
        G[:, j] = D @ C[j] / (C[j] @ C[j])
        if np.linalg.norm(D - np.outer(G[:, j], C[j])) > 1e-5 * max(np.linalg.norm(D), 1e-300):
            raise ValueError("a kinked muscle's Jacobian change is not of rank one")
    return G


def describing_slopes(split, b, G, C, freq_hz=DESCRIBING_HZ) -> tuple:
    """Self-consistent clip slopes of the kinked muscles in the limit of vanishing amplitude.

    Parameters
    ----------
    split : ModalSplit
        The Jacobian with every kinked clip on its clipped side (`modal.modal_split`).
    b : ndarray
        Input vector of the cockpit acceleration (feedback states).
    G, C : ndarray
        Couplings (n, K) and argument gradients (K, n) of the kinked clips.
    freq_hz : float
        Frequency of the describing function (Hz).

    Returns
    -------
    tuple
        (weights in [0, 1] of each clip's Jacobian change, residual of the solve).

    Examples
    --------
    >>> from pilotbdft.analysis.linear.modal import modal_split
    >>> split = modal_split(np.array([[-1.0]]))
    >>> w, res = describing_slopes(split, np.ones(1), np.zeros((1, 1)), np.ones((1, 1)))
    >>> w.tolist()
    [0.5]
    """
    K = C.shape[0]
    s = 2j * np.pi * freq_hz
    Xd, Xw = split.resolvent_apply(s, b), split.resolvent_apply(s, G.astype(complex))
    Ud, Uw = C @ Xd, C @ Xw
    lb = split.left.conj().T @ G
    H0 = np.real(C @ (split.right @ (lb / -split.eigvals[:, None])))   # static, nonzero modes
    H0 = H0 if np.linalg.norm(split.P @ G) <= 1e-8 * max(np.linalg.norm(G), 1e-300) else None
    if H0 is None:   # a clip would drive a conserved direction: no static mean, zero-mean rule
        return np.full(K, 0.5), float("nan")
    scale = max(np.max(np.abs(Ud)), 1e-300)

    def residual(z):   # unknowns scaled by the forced amplitude; the bias is 0 on the kink
        m, U = z[:K] * scale, (z[K:2 * K] + 1j * z[2 * K:]) * scale
        a = np.abs(U)
        r_mean = m - H0 @ clip_mean(m, a)
        r_fund = U - Ud - Uw @ (clip_fundamental(m, a) * U)
        return np.concatenate([r_mean, r_fund.real, r_fund.imag]) / scale
    half = np.linalg.solve(np.eye(K) - 0.5 * Uw, Ud) / scale
    z = so.fsolve(residual, np.concatenate([np.zeros(K), half.real, half.imag]), xtol=1e-12)
    m, U = z[:K] * scale, (z[K:2 * K] + 1j * z[2 * K:]) * scale
    return clip_fundamental(m, np.abs(U)), float(np.max(np.abs(residual(z))))
