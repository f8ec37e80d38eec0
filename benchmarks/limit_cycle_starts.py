"""Where the coupled pilot-vehicle simulation goes from two starts, against the limit cycle
of the closed-loop harmonic balance (docs/rpc.md, section 4).

kp 0.5, alpha 1, a0 0.02, gearing 1.79 x nominal on the example hover roll model. Starts:
the equilibrium with the stick displaced by 0.01 rad, and 0.11 rad along the critical
closed-loop eigenvector of the linear loop (pilot and vehicle states). For each, the
lateral specific force's first-harmonic amplitude in two-period windows over the last
quarter of the run: mean and spread (largest minus smallest, over the mean).

    python benchmarks/limit_cycle_starts.py [--duration 150]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from pilotbdft.analysis.linear.pilot import linear_pilot
from pilotbdft.analysis.linear.statespace import linearize_pilot
from pilotbdft.analysis.loop import closed
from pilotbdft.analysis.loop.margins import loop_transfer
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.vehicle import load_vehicle

GAIN, KP, A0 = 1.79, 0.5, 0.02


def _eigen_start(lp, veh, i, scale):
    """The pilot-and-vehicle state `scale` rad of stick along the closed loop's eigenvector
    nearest the linear critical frequency."""
    pm = build_pilot_model()
    P = linearize_pilot(pm, lp.p, inputs=["accel_lateral", "accel_vertical"], outputs=["stick_angle"], lp=lp)
    L = loop_transfer(P, veh)
    nv = veh.nstates
    lam, vec = np.linalg.eig(np.asarray(L.A) - GAIN * np.asarray(L.B) @ np.asarray(L.C))
    j = int(np.argmax(lam.real))
    v = np.real(vec[:, j] / vec[nv + i, j])
    return np.concatenate([lp.x + scale * v[nv:], scale * v[:nv]])


def _tail(t, ay, f):
    tail = t >= 0.75 * t[-1]
    amp = closed._windows(t[tail], ay[tail], f)
    return amp.mean(), (amp.max() - amp.min()) / amp.mean()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0, help="seconds simulated per start")
    args = ap.parse_args(argv)
    pm = build_pilot_model()
    eq = pm.equations()
    veh = load_vehicle()
    lp = linear_pilot(pm, eq.param_vector({"kp": KP, "alpha": 1.0, "a0": np.full(16, A0)}))
    loop = closed.ClosedLoop(pm, lp, lambda f: veh.freqresp(f)[0])
    i = loop.stick_index
    lc = loop.limit_cycle(GAIN, 5.3, 1.48)
    print(f"closed-loop harmonic balance: A = {lc.amplitude_mps2:.4g} m/s^2, {lc.frequency_hz:.4g} Hz"
          f"{'' if lc.converged else ' (not converged)'}")
    rest = np.concatenate([lp.x, np.zeros(veh.sys.nstates)])
    rest[i] += 0.01
    for label, x0 in (("rest, stick +0.01 rad", rest),
                      ("0.11 rad along the critical eigenvector", _eigen_start(lp, veh.sys, i, 0.11))):
        t0 = time.perf_counter()
        t, _, ay = closed.coupled_run(build_pilot_model, veh.sys, GAIN, lp, i, x0, args.duration)
        mean, spread = _tail(t, ay, lc.frequency_hz)
        print(f"from {label}: A = {mean:.4g} m/s^2 over the last quarter of {args.duration:g} s "
              f"({100 * (mean / lc.amplitude_mps2 - 1):+.1f} % against the cycle), spread "
              f"{100 * spread:.1f} % ({time.perf_counter() - t0:.0f} s wall)")


if __name__ == "__main__":
    main()
