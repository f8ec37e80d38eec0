"""Exact (adjoint + implicit function theorem) sensitivities against finite differences.

Times, in one process, (a) one `response_sensitivity` call giving the derivatives of gain
and phase at every frequency (and of resonance and peak) with respect to all parameters
of the fully symbolic pilot model, and (b) central differences of the same linearised
response for a few parameters (two equilibria + responses each), extrapolated to all
parameters. Prints medians and the ratio. Usage:

    python benchmarks/sensitivity.py [--repeats 3] [--fd-params 5] [--freqs 20]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pilotbdft.analysis.sensitivity import ResponseForms, response_sensitivity  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fd-params", type=int, default=5)
    ap.add_argument("--freqs", type=int, default=20)
    a = ap.parse_args(argv)
    pm = build_pilot_model(symbolic="all")
    eq = pm.equations()
    pv = eq.param_vector({"a0": np.full(16, 0.05), "kp": 0.5, "alpha": 1.0})
    freqs = np.geomspace(0.8, 8, a.freqs)
    t0 = time.perf_counter()
    forms = ResponseForms(pm)
    setup = time.perf_counter() - t0
    z0 = response_sensitivity(pm, pv, freqs, forms=forms).z_eq
    ad = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        response_sensitivity(pm, pv, freqs, forms=forms, z0=z0)
        ad.append(time.perf_counter() - t0)
    fd = []
    for k in range(a.fd_params):
        t0 = time.perf_counter()
        for s in (1, -1):
            pp = pv.copy()
            pp[k] += s * 1e-6 * max(abs(pv[k]), 1e-3)
            response_sensitivity(pm, pp, freqs, forms=forms, z0=z0, resonance=True)
        fd.append(time.perf_counter() - t0)
    n = pv.size
    t_ad, t_fd = statistics.median(ad), statistics.median(fd) * n
    print(f"model: {eq.nx} states, {n} parameters, {a.freqs} frequencies; forms built in {setup:.1f} s")
    print(f"exact, all parameters:            {t_ad:8.2f} s (median of {a.repeats})")
    print(f"central differences, extrapolated: {t_fd:8.2f} s ({a.fd_params} parameters timed)")
    print(f"ratio FD / exact:                  {t_fd / t_ad:8.1f}")


if __name__ == "__main__":
    main()
