"""The reflex latency: a pure delay tau on the reflex signal s = kp x + kv v of eq. (57),
a(t) = clip(a0 + s(t - tau), 0, 1), and its Pade form.

A muscle model with a delay is built in one of two forms (`ReflexDelay.form`):

* ``"exact"``: the model reads the delay as an input per muscle, the correction
  d(t) = s(t - tau) - s(t), and exposes s(t) as an output (`DelayLine` names both). At
  d = 0 the equations are those without delay, so every static tool (equilibrium,
  operating point, Jacobian at rest) is unchanged; the analysis that knows the delay
  supplies d: harmonic balance from the Fourier coefficients of s (a factor
  e^(-j k w tau) - 1 on harmonic k), time marching from a history of s.
* ``"pade"``: n states per muscle realise the (n, n) Pade approximant of e^(-s tau) from
  s to the delayed signal (`pade_state_space`), a plain ODE that every linear tool takes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DELAY_FORMS", "ReflexDelay", "DelayLine", "pade_coefficients", "pade_state_space",
           "pade_response"]

DELAY_FORMS = ("exact", "pade")


@dataclass(frozen=True)
class ReflexDelay:
    """The reflex latency of a muscle and how the model realises it.

    Parameters
    ----------
    tau : float
        Latency (s); 0: no delay (the model is built exactly as without this option).
    form : str
        "exact" (the correction d = s(t - tau) - s(t) is an input) or "pade".
    pade_order : int
        Order n of the (n, n) Pade approximant used by the "pade" form.

    Examples
    --------
    >>> ReflexDelay(0.025).form
    'exact'
    """
    tau: float = 0.0
    form: str = "exact"
    pade_order: int = 3

    @property
    def active(self) -> bool:
        """Whether there is a delay to build (tau > 0)."""
        return self.tau > 0.0


@dataclass(frozen=True)
class DelayLine:
    """Where an exact-form model takes its delayed signals: for muscle i, the output
    `outputs[i]` is s_i(t) and the input `inputs[i]` is d_i(t) = s_i(t - tau) - s_i(t).

    Parameters
    ----------
    tau : float
        The delay (s).
    outputs, inputs : tuple of str
        Output and input names, one per muscle, in the same order.

    Examples
    --------
    >>> line = DelayLine(0.025, ("m.reflex_signal",), ("m.reflex_delay",))
    >>> line.count
    1
    """
    tau: float
    outputs: tuple
    inputs: tuple

    @property
    def count(self) -> int:
        """Number of delayed signals."""
        return len(self.outputs)


def pade_coefficients(n: int) -> np.ndarray:
    """c_k of the (n, n) Pade approximant of e^(-z): N(z)/D(z), D = sum c_k z^k,
    N(z) = D(-z); c_k = (2n - k)! n! / ((2n)! k! (n - k)!).

    Parameters
    ----------
    n : int
        Order (>= 1).

    Returns
    -------
    ndarray
        c_0 .. c_n (c_0 = 1).

    Examples
    --------
    >>> pade_coefficients(2).tolist()
    [1.0, 0.5, 0.08333333333333333]
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"Pade order must be >= 1, got {n}")
    return np.array([math.factorial(2 * n - k) * math.factorial(n)
                     / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
                     for k in range(n + 1)])


def pade_state_space(tau: float, n: int) -> tuple:
    """(A, B, C, D) of the (n, n) Pade approximant of e^(-s tau), controllable canonical
    form in the scaled variable z = s tau (so A, B scale as 1/tau and stay well
    conditioned at any tau).

    Parameters
    ----------
    tau : float
        Delay (s, > 0).
    n : int
        Order.

    Returns
    -------
    tuple
        A (n x n), B (n,), C (n,), D (float): z' = A z + B s, y = C z + D s.

    Examples
    --------
    >>> A, B, C, D = pade_state_space(0.02, 3)
    >>> bool(np.all(np.linalg.eigvals(A).real < 0)), D
    (True, -1.0)
    """
    if not tau > 0:
        raise ValueError(f"delay must be > 0 s, got {tau}")
    c = pade_coefficients(n)
    den = c / c[-1]                                # monic D(z): z^n + ... + den[0]
    num = c * (-1.0) ** np.arange(n + 1) / c[-1]   # N(z) = D(-z), same scaling
    D = num[-1]                                    # (-1)^n
    r = num[:-1] - D * den[:-1]                    # N - D * D(z): degree < n
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:-1]
    B = np.zeros(n)
    B[-1] = 1.0
    return A / tau, B / tau, r.copy(), float(D)


def pade_response(freqs_hz, tau: float, n: int) -> np.ndarray:
    """Frequency response of the Pade state space at `freqs_hz`.

    Parameters
    ----------
    freqs_hz : array_like
        Frequencies (Hz).
    tau : float
        Delay (s).
    n : int
        Order.

    Returns
    -------
    ndarray
        Complex response C (jw I - A)^-1 B + D (the exact delay is e^(-j w tau)).

    Examples
    --------
    >>> h = pade_response([1.0], 0.025, 3)
    >>> round(float(abs(h[0])), 12)
    1.0
    """
    A, B, C, D = pade_state_space(tau, n)
    w = 2 * np.pi * np.atleast_1d(np.asarray(freqs_hz, float))
    return np.array([C @ np.linalg.solve(1j * wk * np.eye(len(B)) - A, B) + D for wk in w])
