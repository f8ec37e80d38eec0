"""Harmonic balance with the reflex delay taken exactly (`DelayTerms`).

An exact-form delayed model (`physiology.delay`, `pm.equations().delay_line`) exposes each
muscle's reflex signal s(t) = kp x + kv v as an output and reads the correction
d(t) = s(t - tau) - s(t) as an input; at d = 0 it is the model without delay. On the
harmonic-balance samples of one period, s is evaluated from the states, transformed, and
its harmonic k multiplied by e^(-j k w tau) - 1: d is then exact for the band-limited
signal the samples carry (the same aliasing bound as the rates, `PeriodicProblem._residual`).

The Newton step of harmonic k inverts the linearised delayed system,

    (j k w I - A - B_d C_s (e^(-j k w tau) - 1))^-1,

A the Jacobian at rest of the model without delay, B_d = df/dd and C_s = ds/dx there (a
dense solve per harmonic); the mean harmonic (k = 0, where the factor vanishes) and the
pins of the conserved quantities are those of the model without delay, whose equilibrium
it shares. The coupled step (`steady.coupling`) takes the orbit's Jacobian at the delayed
inputs on A's dynamic modes but not the delay's own coupling: a preconditioner only, the
residual being exact (pilot, 5 m/s^2, 1-4 Hz: 318 -> 73 iterations, the same orbits to
1e-13). No Floquet multipliers (the monodromy of a delay equation is not a matrix).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["DelayTerms", "delay_terms"]


def delay_terms(prob, B):
    """The delay terms of `prob` (a PeriodicProblem) from its model's delay line, or None.

    Parameters
    ----------
    prob : PeriodicProblem
        The problem, its FullSpace and feedback states set.
    B : ndarray
        df/du of the solved equations at rest (all inputs).

    Returns
    -------
    DelayTerms or None
        None when the model has no exact-form delay (or a zero one).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> delay_terms(SimpleNamespace(_space=SimpleNamespace(base=object())), None) is None
    True
    """
    line = getattr(prob._space.base, "delay_line", None)
    if line is None or not line.tau > 0:
        return None
    return DelayTerms(prob, line, B)


class DelayTerms:
    """The delayed inputs of the harmonic-balance samples and the delayed Newton step.

    Parameters
    ----------
    prob : PeriodicProblem
        The problem (reduced or full equations; the signals come from the full model).
    line : DelayLine
        The model's delayed signals.
    B : ndarray
        df/du of the solved equations at rest.

    Examples
    --------
    >>> DelayTerms.__name__
    'DelayTerms'
    """

    def __init__(self, prob, line, B):
        sp = prob._space
        base = self.base = sp.base
        self.tau = float(line.tau)
        self.cols = np.array([base.input_slices[n].start for n in line.inputs])
        expr = ca.vertcat(*[base.outputs[n] for n in line.outputs])
        self.signal = ca.Function("reflex_signal", [base.t, base.x, base.u, base.p], [expr])
        jac = ca.Function("dsdx", [base.t, base.x, base.u, base.p], [ca.jacobian(expr, base.x)])
        x_full = sp.expand(prob.x_eq[prob.idx][:, None])[:, 0]
        u0 = np.zeros(base.u.numel())
        self.Cs = np.array(jac(0.0, x_full, u0, sp.p_full)) @ sp.P_idx
        self.Bd = np.asarray(B, float)[prob.idx][:, self.cols]
        self.A, self._p, self._maps, self._inverses = prob.A, sp.p_full, {}, {}
        self.BC = self.Bd @ self.Cs

    def inputs(self, t, X_full, U, w):
        """U (nu x N) with the delay corrections d at the N instants t of one period (the
        states X_full there, full vectors): d_k = (e^(-j k w tau) - 1) s_k per harmonic."""
        N = t.size
        if N not in self._maps:
            self._maps[N] = self.signal.map(N, "serial")
        S = np.array(self._maps[N](t[None, :], X_full, U, np.repeat(self._p[:, None], N, 1)))
        Sk = np.fft.rfft(S, axis=1)
        Sk *= np.expm1(-1j * w * self.tau * np.arange(Sk.shape[1]))[None, :]
        if N % 2 == 0:   # the Nyquist bin of a real signal holds no phase: its real part
            Sk[:, -1] = Sk[:, -1].real
        U = np.array(U, float)
        U[self.cols] = np.fft.irfft(Sk, n=N, axis=1)
        return U

    def at(self, t, X_now, X_then, U):
        """U (nu x M) with d = s(x(t - tau)) - s(x(t)) at M instants t, from the full states
        there and a delay earlier (for the orbit's Jacobian, `PeriodicProblem.modal_rows`)."""
        M = t.size
        if M not in self._maps:
            self._maps[M] = self.signal.map(M, "serial")
        P = np.repeat(self._p[:, None], M, 1)
        now, then = (np.array(self._maps[M](t[None, :], X, U, P)) for X in (X_now, X_then))
        U = np.array(U, float)
        U[self.cols] = then - now
        return U

    def resolvent(self, s, r):
        """(s I - A - B_d C_s (e^(-s tau) - 1))^-1 r for s = j k w (scalar, or one per
        column of r), the linearised delayed system's resolvent."""
        s = np.atleast_1d(np.asarray(s, complex))
        r = np.asarray(r, complex)
        vec = r.ndim == 1
        R = r[:, None] if vec else r
        n, BC = self.A.shape[0], self.BC
        key = s.tobytes()
        if key not in self._inverses:   # the same harmonics every iteration: invert once
            if len(self._inverses) > 8:
                self._inverses.clear()
            M = (s[:, None, None] * np.eye(n) - self.A[None]
                 - BC[None] * np.expm1(-s * self.tau)[:, None, None])
            self._inverses[key] = np.linalg.inv(M)
        inv = self._inverses[key]
        out = inv[0] @ R if s.size == 1 else np.einsum("kij,jk->ik", inv, R)
        return out[:, 0] if vec else out
