"""The nonlinear pilot and a linear vehicle in one generated system: the check on the
linear pilot-vehicle margins.

The vehicle enters the pilot's bond graph as signal blocks: an `Integrator` holding its
state (driven by the stick angle's deviation from trim, times the gearing factor k) and a
`Function` giving the specific force at the pilot, which replaces the external airframe
acceleration as the source of every d'Alembert force (the external input still adds to it,
as a disturbance). The loop is then closed inside one set of equations, with the arm's full
nonlinearity (geometry, muscles, reflex clip).

`growth_rate` measures the exponential rate of the response by a variable-projection fit
of one damped sinusoid plus an offset, to compare with the real part of the predicted
closed-loop pole.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from pilotbdft.bondgraph import Function, Integrator

__all__ = ["couple_vehicle", "CoupledRun", "simulate_coupled", "growth_rate", "check_margin"]

_AXIS = {"specific_force_lateral": 2, "specific_force_vertical": 1}   # pilot airframe axes


def couple_vehicle(pm, vehicle, gain=1.0, theta_trim=0.0):
    """Add `vehicle` (StateSpace: stick_angle -> specific-force outputs) to the (not yet
    generated) pilot model `pm`, in place; returns pm. State `vehicle.x` (vehicle states)."""
    if pm._eq is not None:
        raise ValueError("couple the vehicle before generating the pilot's equations")
    A, B, C, D = (np.asarray(M, float) for M in (vehicle.A, vehicle.B, vehicle.C, vehicle.D))
    axes = [_AXIS[o] for o in vehicle.output_labels]
    m = pm.model
    dtheta = lambda s: gain * (s["theta"] - theta_trim)
    veh = m.add(Integrator("vehicle.x", A.shape[0],
                           lambda x, s: ca.mtimes(ca.DM(A), x) + ca.DM(B) * dtheta(s),
                           signal_inputs=("theta",)))
    spring = pm.bodies["stick"].spring
    m.connect_signal(spring, "x", veh, "theta")

    def force(s):
        y = ca.mtimes(ca.DM(C), s["x"]) + ca.DM(D) * dtheta(s)
        f = [0, 0, 0]
        for k, ax in enumerate(axes):
            f[ax] = y[k]
        return s["d"] + ca.vertcat(*f)
    fn = m.add(Function("vehicle.specific_force", force, signal_inputs=("x", "theta", "d")))
    accel = m.elements["airframe_accel"]
    for link in [ln for ln in m.signals if ln.src is accel]:
        link.src, link.src_output = fn, "y"
    m.connect_signal(veh, "x", fn, "x")
    m.connect_signal(spring, "x", fn, "theta")
    m.connect_signal(accel, "u", fn, "d")
    return pm


@dataclass
class CoupledRun:
    """A free response of the coupled system: time (s) and stick angle minus trim (rad)."""
    t: np.ndarray
    theta: np.ndarray
    x_final: np.ndarray


def simulate_coupled(pm, pvec, x0, duration, points=2000, rtol=1e-8, atol=1e-10) -> CoupledRun:
    """Free response of a coupled model from x0 (CVODES over the whole horizon)."""
    from pilotbdft.analysis.compiled import free_integrator
    eq = pm.equations()
    t = np.linspace(0.0, float(duration), int(points) + 1)
    F = free_integrator(eq, t, rtol=rtol, atol=atol)
    X = np.array(F(x0=x0, p=pvec)["xf"])
    i = eq.state_slices[pm.stick_state].start
    theta = np.concatenate([[x0[i]], X[i]])
    return CoupledRun(t, theta, X[:, -1])


def growth_rate(t, y, sigma0, omega0):
    """(sigma 1/s, omega rad/s) of y ~ c + exp(sigma t) (a cos omega t + b sin omega t):
    variable projection (linear least squares for c, a, b inside a nonlinear fit of sigma,
    omega) from the starting guess (sigma0, omega0)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    scale = np.max(np.abs(y - y.mean())) or 1.0

    def basis(z):
        e = np.exp(z[0] * (t - t[0]))
        return np.column_stack([np.ones_like(t), e * np.cos(z[1] * t), e * np.sin(z[1] * t)])

    def resid(z):
        M = basis(z)
        coef, *_ = np.linalg.lstsq(M, y, rcond=None)
        return (M @ coef - y) / scale
    sol = least_squares(resid, [sigma0, omega0], x_scale=[max(abs(sigma0), 0.1), omega0],
                        xtol=1e-12, ftol=1e-12)
    return float(sol.x[0]), float(sol.x[1])


def check_margin(build, pvec, vehicle, factors=(0.9, 1.1), duration=8.0, eps=1e-5,
                 skip=1.0):
    """Closed-loop growth rates measured on the nonlinear coupled system against the linear
    prediction, at gearing factors `factors` x the gain margin. `build()` returns a fresh
    pilot model. Each run starts at the equilibrium, perturbed by `eps` (rad of stick) along
    the critical closed-loop eigenvector; the first `skip` s are not fitted. Returns the
    margins and a list of dicts (factor, gain, predicted and measured sigma and frequency).
    The linearisation is the linear pilot of `pvec` (`linear_pilot`); the simulation runs
    at its parameter vector (l_op filled in), so the two share one reflex."""
    from pilotbdft.analysis.linear.pilot import linear_pilot
    from pilotbdft.analysis.loop.margins import loop_transfer, margins
    from pilotbdft.analysis.linear.statespace import linearize_pilot, reduce
    pm0 = build()
    eq0 = pm0.equations()
    lp = linear_pilot(pm0, pvec)   # the operating point and the kink rule every margin uses
    pvec, x_eq = lp.p, lp.x        # l_op as the linearisation reads it, for the simulation too
    ist = eq0.state_slices[pm0.stick_state].start
    P = linearize_pilot(pm0, pvec, inputs=["accel_lateral", "accel_vertical"],
                        outputs=["stick_angle"], lp=lp)
    m = margins(loop_transfer(reduce(P, "minimal")[0], vehicle))
    if not np.isfinite(m.gain_margin) or m.gain_margin <= 0:
        raise ValueError("the loop has no finite stability boundary to check")
    Lf = loop_transfer(P, vehicle)           # states: vehicle first, then the pilot's
    nv = vehicle.nstates
    rows = []
    for fac in factors:
        k = fac * m.gain_margin
        lam, vec = np.linalg.eig(np.asarray(Lf.A) - k * np.asarray(Lf.B) @ np.asarray(Lf.C))
        j = int(np.argmin(np.abs(lam - 2j * np.pi * m.critical_frequency_hz)))
        v = np.real(vec[:, j] / vec[nv + ist, j])
        pm = couple_vehicle(build(), vehicle, k, x_eq[ist])
        x0 = np.concatenate([x_eq + eps * v[nv:], eps * v[:nv]])
        run = simulate_coupled(pm, pvec, x0, duration, points=int(200 * duration))
        sel = run.t > skip
        s, w = growth_rate(run.t[sel], run.theta[sel] - x_eq[ist], lam[j].real, abs(lam[j].imag))
        rows.append({"factor": fac, "gain": k, "sigma_predicted": float(lam[j].real),
                     "sigma_measured": s, "frequency_predicted_hz": abs(lam[j].imag) / (2 * np.pi),
                     "frequency_measured_hz": w / (2 * np.pi),
                     "max_stick_deviation_rad": float(np.max(np.abs(run.theta - x_eq[ist])))})
    return m, rows
