"""The reflex delay's numbers (issue 27, item 1): python benchmarks/delay.py

Setting: kp = 1.25, kv = 0, a0 = 0.05 for all 16 muscles, tau = the sourced latency
(`pilot.params.reflex_latency()`), lateral excitation. Prints

* harmonic balance with the delay against the method-of-steps march (5 m/s^2; 1, 2, 4 Hz):
  relative gain and phase differences;
* the Pade-3 linear pilot against the exact-delay harmonic balance at 0.01 m/s^2;
* the critical kp where the equilibrium loses stability (bisection on the Pade-3 and
  Pade-5 models' eigenvalues), and the exact delayed characteristic root there.

About 3 minutes on one core.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.analysis.linear.modal import _feedback_states, linearize
from pilotbdft.analysis.linear.pilot import linear_pilot
from pilotbdft.analysis.operating import complete_params, operating_point
from pilotbdft.analysis.steady.delay_march import DelayMarchOptions, delay_march
from pilotbdft.analysis.steady.marching import fit_harmonic
from pilotbdft.analysis.steady.periodic import PeriodicProblem
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import reflex_latency

SETTING = {"a0": [0.05] * 16, "kp": 1.25}


def _operating(pm, kp):
    eq = pm.equations()
    op = operating_point(pm, eq.param_vector({**SETTING, "kp": kp}))
    idx = _feedback_states(eq)
    return eq, op, idx, linearize(eq, op.x, op.p)


def growth(pm, kp):
    """The largest non-neutral eigenvalue at the operating point."""
    _, _, idx, (A, _) = _operating(pm, kp)
    A = A[np.ix_(idx, idx)]
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-9 * np.linalg.norm(A, 2)]
    return lam[np.argmax(lam.real)]


def exact_root(pm, kp, start, tau):
    """A root of det(lam I - A - B_d C_s (e^(-lam tau) - 1)) by fixed-point iteration."""
    eq, op, idx, (A, B) = _operating(pm, kp)
    line = eq.delay_line
    sig = ca.vertcat(*[eq.outputs[n] for n in line.outputs])
    Cs = np.array(ca.Function("c", [eq.x, eq.p], [ca.jacobian(sig, eq.x)])(op.x, op.p))[:, idx]
    BC = B[idx][:, [eq.input_slices[n].start for n in line.inputs]] @ Cs
    A, lam = A[np.ix_(idx, idx)], start
    for _ in range(200):
        ev = np.linalg.eigvals(A + BC * np.expm1(-lam * tau))
        lam, old = ev[np.argmin(np.abs(ev - lam))], lam
        if abs(lam - old) < 1e-12:
            break
    return lam


def main():
    tau = reflex_latency()
    pm = build_pilot_model(reflex_delay=tau)
    eq = pm.equations()
    p, x = complete_params(pm, SETTING)
    stick = eq.state_slices[pm.stick_state].start
    print(f"tau = {tau * 1e3:g} ms")
    amp = 5.0
    prob = PeriodicProblem(eq, x, p, amp, output_index=stick)
    for f in (1.0, 2.0, 4.0):
        sol = prob.solve(f, tol=1e-11)
        fit = fit_harmonic(sol.tau, sol.theta, amp)
        m = delay_march(eq, x, p, amp, f, stick, DelayMarchOptions(rtol=1e-9, atol=1e-11, tol=1e-7))
        print(f"HB vs march, {amp:g} m/s^2, {f:g} Hz: gain {fit.gain:.6g} rad/(m/s^2), "
              f"rel. diff {m.gain / fit.gain - 1:+.2e}, phase diff {m.phase_deg - fit.phase_deg:+.2e} deg "
              f"({sol.iterations} HB iterations, {sol.harmonics} harmonics; {m.cycles} periods marched)")
    amp, freqs = 0.01, [1.0, 3.0, 6.0]
    lp = linear_pilot(pm.pade(), pm.pade().equations().param_vector(SETTING))
    gain, phase = lp.bdft(freqs)
    prob = PeriodicProblem(eq, x, p, amp, output_index=stick)
    for k, f in enumerate(freqs):
        sol = prob.solve(f, tol=1e-10)
        fit = fit_harmonic(sol.tau, sol.theta, amp)
        print(f"Pade-3 linear vs HB, {amp:g} m/s^2, {f:g} Hz: rel. gain diff {gain[k] / fit.gain - 1:+.2e}, "
              f"phase diff {phase[k] - fit.phase_deg:+.2e} deg")
    print(f"without delay, growth rate at kp = 20: {growth(build_pilot_model(), 20.0).real:+.3f} 1/s")
    for n in (3, 5):
        pade = build_pilot_model(reflex_delay=tau, reflex_delay_form="pade", reflex_delay_pade=n)
        lo, hi = 1.25, 20.0
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if growth(pade, mid).real < 0 else (lo, mid)
        lam = growth(pade, hi)
        print(f"Pade-{n}: critical kp in [{lo:.4f}, {hi:.4f}], eigenvalue {lam:.4f} 1/s "
              f"({abs(lam.imag) / (2 * np.pi):.3f} Hz)")
    root = exact_root(pm, hi, lam, tau)
    print(f"exact delayed characteristic root at kp = {hi:.4f}: {root:.5f} 1/s")


if __name__ == "__main__":
    main()
