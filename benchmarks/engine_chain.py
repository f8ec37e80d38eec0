"""Benchmark: the pilotbdft bond-graph engine on the mass-spring-damper chain.

The system is the one of ``benchmarks/baselines.py``: ``n`` masses of 1 kg, ``n - 1``
springs of 100 N/m each with a parallel 0.5 N*s/m damper between consecutive masses,
force ``sin(2*pi*t)`` N on mass 0, zero initial state, 10 s on a 1001-point grid,
``rtol = 1e-6``, ``atol = 1e-8``; ``2n - 1`` states.

For each n it measures (median of ``--repeats`` runs in one process):

* engine (a) *build*: the ``Model`` (elements, bonds, signal link);
* engine (b) *generate*: ``generate(model)`` (causality + CasADi SX equations, with the
  default per-bond outputs);
* engine (c) *compile*: ``build_integrator(...)`` (the CasADi CVODES integrator object);
* engine (d) *simulate*: one call of that integrator over the 1001-point grid;
* the SciPy baseline ``scipy_chain_simulate(n)`` (``solve_ivp`` BDF, hand-written NumPy
  right-hand side, finite-difference Jacobian; median of ``--scipy-repeats`` after one
  warm-up run; only the ``solve_ivp`` call is timed);
* the BondGraphTools 0.4.6 equation time ``bgt_chain_equation_time(n)`` (one run: build
  the chain + ``constitutive_relations``).

Before timing, every n is checked: the engine must have ``2n - 1`` states and its
trajectory must agree with the SciPy baseline to ``--check-rtol`` (relative to the
largest magnitude of each state group, momenta and compressions).

Run ``python benchmarks/engine_chain.py`` (all sizes 10, 20, 40, BGT for all), or
``--quick`` (n = 10, 20; no BGT beyond 20), or ``--skip-bgt-over N``.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

if __package__ in (None, ""):  # run as a script: make `pilotbdft` and `baselines` importable
    _here = Path(__file__).resolve().parent
    sys.path.insert(0, str(_here.parent))
    sys.path.insert(0, str(_here))
    import baselines  # type: ignore  # noqa: E402
else:  # pragma: no cover - imported as benchmarks.engine_chain
    from . import baselines  # noqa: E402

from pilotbdft.bondgraph import (C, I, Input, Model, MSe, One, R, Zero,  # noqa: E402
                                 build_integrator, generate)

T_END = 10.0
N_OUT = 1001
RTOL = 1e-6
ATOL = 1e-8
INPUT_NAME = "F_in"


def build_engine_chain(n: int, m: float = baselines.MASS, k: float = baselines.STIFFNESS,
                       c: float = baselines.DAMPING) -> Model:
    """The benchmark chain as a pilotbdft bond graph (same topology as the BGT one).

    One 1-junction ``v{i}`` per mass with its inertia ``I{i}``; the modulated effort
    source ``F`` (fed by the input ``F_in``) on ``v0``; between ``v{j}`` and ``v{j+1}``
    a 0-junction ``s{j}`` (common spring/damper force) whose third bond goes to a
    1-junction ``dv{j}`` (relative velocity ``v_j - v_{j+1}``) carrying the spring
    ``C{j}`` and the damper ``R{j}``. All inertias are added before all springs, so the
    state vector is ``[p_0..p_{n-1}, q_0..q_{n-2}]`` as in the baselines.
    """
    model = Model(f"chain{n}")
    masses, inertias = [], []
    for i in range(n):
        masses.append(model.add(One(f"v{i}")))
        inertias.append(model.add(I(f"I{i}", m)))
    springs = [model.add(C(f"C{j}", k)) for j in range(n - 1)]
    inp = model.add(Input(INPUT_NAME, 1))
    src = model.add(MSe("F", lambda s: s["u"], signal_inputs=("u",)))
    model.connect_signal(inp, "u", src, "u")
    model.bond(src, masses[0])
    for i in range(n):
        model.bond(masses[i], inertias[i])
    for j in range(n - 1):
        force = model.add(Zero(f"s{j}"))
        rel = model.add(One(f"dv{j}"))
        model.bond(masses[j], force)
        model.bond(force, masses[j + 1])
        model.bond(force, rel)
        model.bond(rel, springs[j])
        model.bond(rel, model.add(R(f"R{j}", c)))
    return model


def _force(t):
    return ca.sin(2 * ca.pi * baselines.FORCE_FREQ_HZ * t)


def _t_grid():
    return np.linspace(0.0, T_END, N_OUT)


def _state_matrix(eq, X):
    """Engine states (in eq order) -> baseline order [p_0..p_{n-1}, q_0..q_{n-2}]."""
    n = (eq.nx + 1) // 2
    order = [f"I{i}" for i in range(n)] + [f"C{j}" for j in range(n - 1)]
    return np.vstack([X[eq.state_slices[name]] for name in order])


def engine_run(n: int):
    """One full engine run; returns (times dict, eq, X of shape (2n-1, N_OUT))."""
    tg = _t_grid()
    t0 = time.perf_counter()
    model = build_engine_chain(n)
    t1 = time.perf_counter()
    eq = generate(model)
    t2 = time.perf_counter()
    F = build_integrator(eq, tg, inputs={INPUT_NAME: _force}, rtol=RTOL, atol=ATOL)
    t3 = time.perf_counter()
    sol = F(x0=eq.state_vector(), p=eq.param_vector())
    t4 = time.perf_counter()
    X = np.hstack([eq.state_vector()[:, None], np.array(sol["xf"])])
    times = {"build": t1 - t0, "generate": t2 - t1, "compile": t3 - t2, "simulate": t4 - t3}
    return times, eq, _state_matrix(eq, X)


def check_against_scipy(n: int, rtol: float):
    """Engine vs SciPy baseline: state count and trajectory. Returns the relative errors."""
    _, eq, X = engine_run(n)
    if eq.nx != 2 * n - 1:
        raise AssertionError(f"n={n}: engine has {eq.nx} states, expected {2 * n - 1}")
    _, Y, _ = baselines.scipy_chain_simulate(n, T_END, RTOL, ATOL)
    errs = {}
    for label, sl in (("p", slice(0, n)), ("q", slice(n, 2 * n - 1))):
        scale = np.max(np.abs(Y[sl]))
        errs[label] = float(np.max(np.abs(X[sl] - Y[sl])) / scale)
    if max(errs.values()) > rtol:
        raise AssertionError(f"n={n}: engine trajectory differs from the SciPy baseline: "
                             f"relative max errors {errs} > {rtol}")
    return errs


def machine_info() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")),
                       cpu)
    except OSError:
        pass
    import scipy
    parts = [f"nproc={os.cpu_count()}", f"cpu={cpu or 'unknown'}",
             f"python={platform.python_version()}", f"casadi={ca.__version__}",
             f"numpy={np.__version__}", f"scipy={scipy.__version__}",
             f"platform={platform.platform()}"]
    try:
        from importlib.metadata import version
        parts.append(f"BondGraphTools={version('BondGraphTools')}")
        parts.append(f"sympy={version('sympy')}")
    except Exception:  # noqa: BLE001 - informational only
        pass
    return ", ".join(parts)


def _fmt(x, spec=".4f"):
    return "-" if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=None,
                        help="chain sizes (default 10 20 40; 10 20 with --quick)")
    parser.add_argument("--repeats", type=int, default=5, help="engine repeats (median)")
    parser.add_argument("--scipy-repeats", type=int, default=3, help="scipy repeats (median)")
    parser.add_argument("--skip-bgt-over", type=int, default=None, metavar="N",
                        help="skip BondGraphTools for chains with more than N masses")
    parser.add_argument("--skip-bgt", action="store_true", help="skip BondGraphTools entirely")
    parser.add_argument("--quick", action="store_true",
                        help="n = 10, 20 and BondGraphTools only up to n = 20")
    parser.add_argument("--check-rtol", type=float, default=1e-4,
                        help="allowed relative deviation from the SciPy trajectory")
    args = parser.parse_args(argv)
    sizes = args.sizes or ([10, 20] if args.quick else [10, 20, 40])
    skip_over = args.skip_bgt_over
    if args.quick and skip_over is None:
        skip_over = 20

    print(f"machine: {machine_info()}")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    print(f"engine repeats: {args.repeats} (median), scipy: {args.scipy_repeats} after 1 "
          "warm-up (median), BGT: 1 run; times in seconds, noisy: medians are quoted")

    # warm-up: loads the CVODES plugin and first-use CasADi code paths (untimed)
    engine_run(3)

    rows = []
    for n in sizes:
        errs = check_against_scipy(n, args.check_rtol)
        print(f"n={n}: {2 * n - 1} states, matches SciPy (rel. max error p {errs['p']:.1e}, "
              f"q {errs['q']:.1e})", flush=True)
        runs = [engine_run(n)[0] for _ in range(args.repeats)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        med_total = statistics.median(sum(r.values()) for r in runs)
        baselines.scipy_chain_simulate(n, T_END, RTOL, ATOL)  # warm-up
        scipy_t = statistics.median(baselines.scipy_chain_simulate(n, T_END, RTOL, ATOL)[2]
                                    for _ in range(args.scipy_repeats))
        bgt_t, bgt_note = None, ""
        if args.skip_bgt or (skip_over is not None and n > skip_over):
            bgt_note = "skipped"
        else:
            try:
                bgt_t, _ = baselines.bgt_chain_equation_time(n)
            except RuntimeError as exc:
                bgt_note = f"error: {exc}"
        rows.append((n, med, med_total, scipy_t, bgt_t, bgt_note))
        print(f"n={n}: engine runs (build+generate, compile, simulate): "
              + "; ".join(f"{r['build'] + r['generate']:.3f}, {r['compile']:.3f}, "
                          f"{r['simulate']:.3f}" for r in runs)
              + f" | scipy {scipy_t:.3f} | BGT {_fmt(bgt_t, '.2f') if bgt_t else bgt_note}",
              flush=True)

    head = (f"{'n':>4} {'states':>6} {'build':>8} {'generate':>9} {'compile':>8} "
            f"{'simulate':>9} {'total':>8} {'scipy':>8} {'BGT':>9} "
            f"{'BGT/(b+g)':>10} {'scipy/sim':>10}")
    print()
    print(head)
    print("-" * len(head))
    for n, med, total, scipy_t, bgt_t, note in rows:
        eqgen = med["build"] + med["generate"]
        ratio_eq = f"{bgt_t / eqgen:.0f}x" if bgt_t else "-"
        ratio_sim = f"{scipy_t / med['simulate']:.1f}x"
        print(f"{n:>4} {2 * n - 1:>6} {med['build']:>8.4f} {med['generate']:>9.4f} "
              f"{med['compile']:>8.4f} {med['simulate']:>9.4f} {total:>8.4f} {scipy_t:>8.4f} "
              f"{(format(bgt_t, '.2f') if bgt_t else note[:9]):>9} {ratio_eq:>10} "
              f"{ratio_sim:>10}")
    print()
    print("BGT/(b+g): equation-generation speed-up over BondGraphTools (goal >= 30x); "
          "scipy/sim: simulation speed-up over SciPy BDF (goal >= 10x).")
    print("total = median over runs of build+generate+compile+simulate.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
