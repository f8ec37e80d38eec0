"""Benchmark of the main job and of the activation optimisers.

    python benchmarks/bdft_job.py            # BDFT job split + naive baseline
    python benchmarks/bdft_job.py --optim    # also Nelder-Mead vs gradient on one setting

Part 1 times the default `pilotbdft bdft` work (20 frequencies, the chapter's two settings
plus the bare stick): activation optimisation (gradient), compilation of the cycle-time
integrator, and the steady-state sweeps. The baseline, in the same process, is the naive
approach: for every frequency a fresh integrator over a fixed 10 s horizon (no steady-state
detection, no batching), fitted on its last 2 s. Ratios = baseline / ours.
Part 2 runs both optimisers on (kp, alpha) = (0.5, 1) and reports time, evaluations, J.
Machines are noisy: run it twice and compare the ratios, not the seconds.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pilotbdft.analysis.steady.marching import fit_harmonic  # noqa: E402
from pilotbdft.analysis.activations.optimize import optimize_activations  # noqa: E402
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner  # noqa: E402
from pilotbdft.bondgraph import simulate  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402

SETTINGS = [(0.5, 1.0), (1.25, 5.0)]
FREQS = np.geomspace(0.8, 8.0, 20)


def naive_sweep(pm, pv_values, freqs, t_end=10.0):
    eq = pm.equations()
    gains = []
    x0 = pm.initial_state(0.0)
    for f in freqs:
        ds = simulate(eq, t_end, n_out=int(t_end * 64 * 8) + 1, x0=x0, params=pv_values, rtol=1e-7,
                      atol=1e-9, inputs={"airframe_accel": lambda t, f=f: ca.vertcat(0, 0, ca.sin(2 * ca.pi * f * t))},
                      outputs=[])
        t = ds.time.values
        th = ds[f"state:{pm.stick_state}"].values[:, 0]
        keep = t >= t_end - 2.0
        gains.append(fit_harmonic(f * t[keep], th[keep]).gain)
    return np.array(gains)


def part1():
    tic = time.perf_counter()
    pm = build_pilot_model()
    pm.equations()
    t_build = time.perf_counter() - tic
    opt = {}
    t_opt = 0.0
    for kp, alpha in SETTINGS:
        t0 = time.perf_counter()
        opt[(kp, alpha)] = optimize_activations(pm, "gradient", kp=kp, alpha=alpha)
        t_opt += time.perf_counter() - t0
    t0 = time.perf_counter()
    runner = SweepRunner(pm)
    bare = SweepRunner(build_pilot_model(with_pilot=False))
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours = {}
    for kp, alpha in SETTINGS:
        ours[(kp, alpha)] = runner.run(Setting(kp, 0.0, alpha), FREQS, opt[(kp, alpha)].a0)["gain"].values
    bare.run(Setting(0, 0, 1, 1.0, False), FREQS)
    t_sweep = time.perf_counter() - t0
    t0 = time.perf_counter()
    naive = {}
    for kp, alpha in SETTINGS:
        naive[(kp, alpha)] = naive_sweep(pm, {"kp": kp, "alpha": alpha, "a0": opt[(kp, alpha)].a0}, FREQS)
    t_naive = (time.perf_counter() - t0) * 3 / 2   # the bare stick is cheap; scale to 3 sweeps
    dev = max(np.max(np.abs(naive[s] / ours[s] - 1)) for s in SETTINGS)
    total = t_build + t_opt + t_compile + t_sweep
    print(f"default job: build+generate {t_build:.2f} s, optimisation {t_opt:.1f} s "
          f"({len(SETTINGS)} settings), compile {t_compile:.2f} s, sweeps {t_sweep:.2f} s "
          f"(3 x {len(FREQS)} frequencies), total {total:.1f} s")
    print(f"naive fixed-10-s sweeps (estimated for 3 sweeps) {t_naive:.1f} s -> sweep speed-up "
          f"{t_naive / t_sweep:.1f}x; max gain difference naive vs steady-state {dev * 100:.2f} % "
          "(the naive 10 s horizon has not always settled)")


def part2(maxiter):
    pm = build_pilot_model()
    rows = []
    for method in ("gradient", "nelder-mead"):
        r = optimize_activations(pm, method, kp=0.5, alpha=1.0, maxiter=maxiter)
        rows.append(r)
        print(f"{method:<12} J={r.J:.6g} evaluations={r.evaluations} iterations={r.iterations} "
              f"wall={r.wall_time_s:.1f} s posture error={r.posture_error_rad:.4f} rad")
    g, nm = rows
    per_nm = nm.wall_time_s / max(1, nm.evaluations)
    per_g = g.wall_time_s / max(1, g.evaluations)
    # time for each method to first reach the other's final J (+1 %), from the histories
    nm_hit = next((i for i, J in enumerate(nm.history) if J <= g.J * 1.01), None)
    g_hit = next((i for i, J in enumerate(g.history) if J <= nm.J * 1.01), None)
    if nm_hit is None:
        print(f"Nelder-Mead never reached the gradient method's J (+1 %) in {nm.evaluations} "
              f"evaluations ({nm.wall_time_s:.1f} s): ratio > {nm.wall_time_s / g.wall_time_s:.1f}x")
    else:
        print(f"Nelder-Mead reached the gradient method's J (+1 %) after {nm_hit + 1} evaluations "
              f"(~{(nm_hit + 1) * per_nm:.1f} s): ratio {(nm_hit + 1) * per_nm / g.wall_time_s:.1f}x")
    if g_hit is not None:
        print(f"the gradient method reached Nelder-Mead's final J (+1 %) after {g_hit + 1} "
              f"evaluations (~{(g_hit + 1) * per_g:.1f} s): ratio "
              f"{nm.wall_time_s / ((g_hit + 1) * per_g):.1f}x for the same J")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--optim", action="store_true")
    ap.add_argument("--nm-maxiter", type=int, default=100, help="Nelder-Mead budget = this x 16 evaluations")
    a = ap.parse_args()
    part1()
    if a.optim:
        part2(a.nm_maxiter)
