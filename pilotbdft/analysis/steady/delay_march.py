"""Time marching with the reflex delay: the method of steps on CVODES with a dense history.

The exact-form delayed model (`physiology.delay`) reads d(t) = s(t - tau) - s(t). Time is
cut into nodes t_i = i h with h = T / n (n nodes per excitation period T, chosen so that
tau / h >= `steps_per_delay`); at every node the march keeps s and its rate
s' = (ds/dx) f. A chunk of m = ceil(tau / h) - 1 steps from node J needs s(t - tau) only
on [t_J - tau, t_J + m h - tau], inside the history up to node J: there s(t - tau) is the
piecewise cubic Hermite interpolant of the stored (s, s') (C1, fourth-order accurate: an
error of h^4/384 max|s''''|), and CVODES (BDF, the stiff pivot) integrates the chunk as an
ODE with it as a known input, on the deviation from the equilibrium scaled by the
amplitude (as `compiled.cycle_integrator`). Before t = 0 the arm rests at the equilibrium
(s = s_eq, s' = 0) and the excitation a(t) = A sin(w t) starts at t = 0.

Accuracy: the Hermite history and CVODES' tolerances; the march stops when the first
harmonic of the stick angle over one period changes, extrapolated over the geometric tail
of the transient, by less than `tol` of it. The grid holds whole periods, so the first
harmonic is the DFT of the last period's n samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from pilotbdft.vehicle.excitation import get_axis
from pilotbdft.analysis.solver_errors import SUNDIALS_QUIET

__all__ = ["DelayMarchOptions", "DelayedResponse", "delay_march", "hermite"]


@dataclass(frozen=True)
class DelayMarchOptions:
    """How `delay_march` marches.

    Parameters
    ----------
    steps_per_delay : int
        Nodes per delay at least (tau / h >= this; the Hermite history's resolution).
    rtol, atol : float
        CVODES' tolerances (on the deviation scaled by the amplitude).
    tol : float
        Change of the stick angle's first harmonic per period (extrapolated) accepted as
        periodic, relative to it.
    max_cycles, min_cycles : int
        Periods marched at most and at least.
    axis : str
        Excitation axis (`vehicle.excitation`).

    Examples
    --------
    >>> DelayMarchOptions().steps_per_delay
    8
    """
    steps_per_delay: int = 8
    rtol: float = 1e-10
    atol: float = 1e-12
    tol: float = 1e-8
    max_cycles: int = 400
    min_cycles: int = 4
    axis: str = "lateral"


@dataclass
class DelayedResponse:
    """One frequency's marched response.

    Parameters
    ----------
    freq : float
        Frequency (Hz).
    harmonic : complex
        First harmonic of the stick angle over the last period, per unit amplitude:
        theta ~ offset + Im(harmonic e^(j w t)) (gain = abs, phase = angle).
    theta : ndarray
        The stick angle over the last period (n samples, t = k T / n).
    cycles : int
        Periods marched.
    converged : bool
        Whether the change fell below `tol`.
    change : float
        The last extrapolated relative change.

    Examples
    --------
    >>> DelayedResponse(1.0, 0.01j, np.zeros(4), 5, True, 0.0).gain
    0.01
    """
    freq: float
    harmonic: complex
    theta: np.ndarray
    cycles: int
    converged: bool
    change: float

    @property
    def gain(self) -> float:
        """Stick angle per unit excitation at the frequency (rad/(m/s^2))."""
        return float(abs(self.harmonic))

    @property
    def phase_deg(self) -> float:
        """Phase relative to the excitation A sin(w t) (deg)."""
        return float(np.degrees(np.angle(self.harmonic)))


def hermite(y0, y1, d0, d1, h, theta):
    """Cubic Hermite interpolant on one interval: values y0, y1, rates d0, d1 at its ends,
    length h, at the fraction theta of it (NumPy or CasADi).

    Parameters
    ----------
    y0, y1, d0, d1 : array_like or casadi.SX
        End values and rates.
    h : float or casadi.SX
        Interval length.
    theta : float or casadi.SX
        Position in the interval (0 to 1).

    Returns
    -------
    array_like or casadi.SX
        The interpolated value.

    Examples
    --------
    >>> hermite(0.0, 1.0, 0.0, 3.0, 1.0, 0.5)   # t^3 on [0, 1]
    0.125
    """
    t2, t3 = theta * theta, theta * theta * theta
    return ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + theta) * h * d0
            + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * d1)


class _Chunk:
    """The CVODES integrator of one chunk (m steps) and the node function (s, s')."""

    def __init__(self, eq, line, m, axis, opts):
        ns, nx = line.count, eq.nx
        self.m = m
        cols = [eq.input_slices[n].start for n in line.inputs]
        acc = eq.input_slices["airframe_accel"]
        S = ca.Function("s", [eq.t, eq.x, eq.u, eq.p],
                        [ca.vertcat(*[eq.outputs[n] for n in line.outputs])])
        f = eq.function()
        xi, eta = ca.SX.sym("xi"), ca.SX.sym("eta", nx)
        p, xref = ca.SX.sym("p", eq.p.numel()), ca.SX.sym("xref", nx)
        w, amp, t0, h, phi = (ca.SX.sym(k) for k in ("w", "amp", "t0", "h", "phi"))
        Y, D = ca.SX.sym("Y", ns, m + 2), ca.SX.sym("D", ns, m + 2)
        direction = ca.DM(axis.vector())

        def inputs(t, x, s_delayed):
            u = ca.SX.zeros(eq.u.numel())
            u[acc.start:acc.stop] = amp * ca.sin(w * t) * direction
            s_now = S(t, x, ca.SX.zeros(eq.u.numel()), p)
            for k, c in enumerate(cols):
                u[c] = s_delayed[k] - s_now[k]
            return u

        pos = xi + phi                                 # in history nodes from node J - m - 1
        i = ca.fmin(ca.fmax(ca.floor(pos), 0), m)
        pick = lambda M, off: sum(ca.if_else(i == j, M[:, j + off], 0) for j in range(m + 1))
        s_del = hermite(pick(Y, 0), pick(Y, 1), pick(D, 0), pick(D, 1), h, pos - i)
        x = xref + amp * eta
        t = t0 + xi * h
        ode = h * f(t, x, inputs(t, x, s_del), p) / amp
        pall = ca.vertcat(p, xref, w, amp, t0, h, phi, ca.vec(Y), ca.vec(D))
        self.integ = ca.integrator("delay_chunk", "cvodes", {"x": eta, "p": pall, "t": xi, "ode": ode},
                                   0.0, [float(k) for k in range(1, m + 1)],
                                   opts)
        # s and s' at a node, from its state and the delayed signal there
        xs, sd = ca.SX.sym("x", nx), ca.SX.sym("sd", ns)
        ts = ca.SX.sym("t")
        u = inputs(ts, xs, sd)
        s_expr = S(ts, xs, u, p)
        sdot = ca.jtimes(s_expr, xs, f(ts, xs, u, p))
        self.node = ca.Function("node", [ts, xs, sd, p, w, amp], [s_expr, sdot])
        self.S = S


def delay_march(eq, x_eq, pvec, amplitude, freq, stick_index,
                options: DelayMarchOptions | None = None) -> DelayedResponse:
    """March one frequency of a delayed model to its periodic steady state.

    Parameters
    ----------
    eq : Equations
        The exact-form delayed model (`eq.delay_line` set by `PilotModel.equations`).
    x_eq, pvec : array_like
        Its static equilibrium and parameter vector.
    amplitude : float
        Excitation amplitude (m/s^2).
    freq : float
        Frequency (Hz).
    stick_index : int
        Index of the stick-angle state.
    options : DelayMarchOptions, optional
        Resolution, tolerances, cycle limits, axis.

    Returns
    -------
    DelayedResponse
        The last period and its first harmonic.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model(with_pilot=False)
    >>> delay_march(pm.equations(), None, None, 1.0, 1.0, 0)
    Traceback (most recent call last):
    ValueError: the model has no reflex delay to march (build it with reflex_delay > 0)
    """
    line = getattr(eq, "delay_line", None)
    if line is None:
        raise ValueError("the model has no reflex delay to march (build it with reflex_delay > 0)")
    o = options or DelayMarchOptions()
    x_eq, pvec = np.asarray(x_eq, float), np.asarray(pvec, float)
    T, tau = 1.0 / float(freq), float(line.tau)
    n = int(math.ceil(o.steps_per_delay * T / tau))
    h = T / n
    ratio = tau / h
    m = int(math.ceil(ratio - 1e-12)) - 1           # steps per chunk
    phi = math.ceil(ratio - 1e-12) - ratio
    from pilotbdft.bondgraph.memo import memo
    ch = memo(eq, ("delay_chunk", m, o.axis, o.rtol, o.atol), lambda: _Chunk(
        eq, line, m, get_axis(o.axis),
        {"abstol": o.atol, "reltol": o.rtol, "max_num_steps": 200000, **SUNDIALS_QUIET}))
    w, amp = 2 * np.pi * float(freq), float(amplitude)
    s_eq = np.array(ch.S(0.0, x_eq, np.zeros(eq.u.numel()), pvec)).ravel()
    hist_s = [s_eq] * (m + 2)                      # nodes -m-1 .. 0 (at rest before t = 0)
    hist_d = [np.zeros_like(s_eq)] * (m + 2)
    theta = [float(x_eq[stick_index])]              # node 0
    eta, J = np.zeros(eq.nx), 0
    prev = prev_change = None
    change, cycles, converged, harmonic = np.inf, 0, False, 0j
    while cycles < o.max_cycles:
        Y = np.array(hist_s[-(m + 2):]).T
        D = np.array(hist_d[-(m + 2):]).T
        pall = np.concatenate([pvec, x_eq, [w, amp, J * h, h, phi], Y.ravel("F"), D.ravel("F")])
        out = np.array(ch.integ(x0=eta, p=pall)["xf"])
        eta = out[:, -1]
        for k in range(1, m + 1):   # the new nodes' s and s', from the delayed s there
            x = x_eq + amp * out[:, k - 1]
            pos = k + phi                            # history position of t - tau
            i = min(max(int(math.floor(pos)), 0), m)
            sd = hermite(Y[:, i], Y[:, i + 1], D[:, i], D[:, i + 1], h, pos - i)
            s, sdot = (np.array(v).ravel() for v in ch.node((J + k) * h, x, sd, pvec, w, amp))
            hist_s.append(s)
            hist_d.append(sdot)
            theta.append(float(x[stick_index]))
        del hist_s[:-(m + 2)], hist_d[:-(m + 2)]
        J += m
        while len(theta) > (cycles + 1) * n:       # a period is complete
            cycles += 1
            period = np.array(theta[(cycles - 1) * n:cycles * n])
            c = np.fft.fft(period)[1] * 2 / n       # theta ~ Re(c e^{jwt})
            harmonic = 1j * c / amp                 # = Im(harmonic e^{jwt}) per unit amplitude
            if prev is not None:
                step = abs(harmonic - prev) / max(abs(harmonic), 1e-300)
                r = step / prev_change if prev_change else 1.0
                change = step * (max(1.0, r / (1 - r)) if r < 0.8 else 1.0)
                prev_change = step
            else:
                prev_change = None
            prev = harmonic
            if cycles >= o.min_cycles and change <= o.tol:
                converged = True
                break
        if converged:
            break
    last = np.array(theta[(cycles - 1) * n:cycles * n])
    return DelayedResponse(float(freq), complex(harmonic), last, cycles, converged, float(change))
