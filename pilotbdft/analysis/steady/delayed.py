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
it shares. The orbit-Jacobian coupling and the Floquet multipliers are not used with a
delay (the monodromy of a delay equation is not a finite matrix).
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
        self.A, self._p, self._maps = prob.A, sp.p_full, {}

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

    def resolvent(self, s, r):
        """(s I - A - B_d C_s (e^(-s tau) - 1))^-1 r for s = j k w (scalar, or one per
        column of r), the linearised delayed system's resolvent."""
        s = np.atleast_1d(np.asarray(s, complex))
        r = np.asarray(r, complex)
        vec = r.ndim == 1
        R = r[:, None] if vec else r
        n = self.A.shape[0]
        BC = self.Bd @ self.Cs
        out = np.empty(R.shape, complex)
        for j in range(R.shape[1]):
            sj = s[j] if s.size > 1 else s[0]
            M = sj * np.eye(n) - self.A - BC * np.expm1(-sj * self.tau)
            out[:, j] = np.linalg.solve(M, R[:, j])
        return out[:, 0] if vec else out
