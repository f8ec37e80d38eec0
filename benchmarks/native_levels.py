"""Compile time of the main job's native libraries at -O0 and -O1 (analysis.native).

    python benchmarks/native_levels.py [--repeats 2] [--cse-only | --runtime]

Fills an empty native cache (a temporary PILOTBDFT_CACHE_DIR) as `pilotbdft compile` does,
through a compiler wrapper (the CC variable) that keeps a copy of every generated C source.
Then compiles each source over the size threshold (`native.LARGE_SOURCE_BYTES`) at -O0 and
at -O1, one compiler at a time, and prints the size, the median wall time and the peak
compiler memory of each, with the date and the load average. The run-time cost of the
quick level shows in `benchmarks/main_job.py` (the cold run on the cache an empty-cache run
left, against the one after `pilotbdft compile`). Also the pilot's full Jacobian built
with CasADi's common-subexpression elimination (`cse`), one of the issue's ways to shrink the
generated code: instructions, source size, compile time at -O0 and evaluation time against
the Jacobian without it. `--runtime`: the run-time cost of the levels, one a0 optimisation
with the optimiser's CVODES adjoint library built from the units a first run compiles, at
-O0, at -O1, at -O1 but its Jacobian jacF, at -O1 for its functions under 0.3 MB only, and
without jacF (CasADi then derives it).
"""
from __future__ import annotations

import argparse
import datetime
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def collect_sources(folder: Path) -> list:
    """The C sources `pilotbdft compile` generates, copied into `folder` by a CC wrapper."""
    from pilotbdft.analysis import native
    real = native._compiler()
    if real is None:
        raise SystemExit("no C compiler (CC, gcc, cc): nothing to measure")
    wrapper = folder / "cc.sh"
    wrapper.write_text(f'#!/bin/sh\nfor a in "$@"; do case "$a" in *.c) cp "$a" {folder}/$(basename "$a" .c)_$$.c;; esac; done\n'
                       f'exec {real} "$@"\n')
    wrapper.chmod(0o755)
    env = {**os.environ, "CC": str(wrapper), "PILOTBDFT_CACHE_DIR": str(folder / "cache"),
           "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "pilotbdft", "compile"], env=env, check=True,
                   capture_output=True, text=True)
    return sorted(folder.glob("*.c")), real


def time_compile(cc, src: Path, level: str, repeats: int):
    """Median wall seconds and the peak memory (MB) of compiling src at `level`."""
    walls = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([cc, level, "-shared", "-fPIC", str(src), "-o", f"{tmp}/x.so"], check=True)
            walls.append(time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return statistics.median(walls), peak


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--cse-only", action="store_true", help="only the full Jacobian with and without cse")
    p.add_argument("--runtime", action="store_true",
                   help="only the optimiser's CPU with the adjoint library at each level, and without jacF")
    a = p.parse_args(argv)
    if a.runtime:
        runtime_report(a.repeats)
        return
    if a.cse_only:
        cse_report(a.repeats)
        return
    from pilotbdft.analysis import native
    with tempfile.TemporaryDirectory() as tmp:
        sources, cc = collect_sources(Path(tmp))
        large = [s for s in sources if s.stat().st_size > native.LARGE_SOURCE_BYTES]
        now = datetime.datetime.now(datetime.timezone.utc)
        print(f"native levels, {now:%Y-%m-%d %H:%M} UTC, {os.cpu_count()} cores, load average "
              f"{os.getloadavg()[0]:.2f}; {len(sources)} sources, {len(large)} over "
              f"{native.LARGE_SOURCE_BYTES / 1e6:g} MB; median of {a.repeats}")
        print(f"{'source':<22} {'MB':>5} {'-O0 [s]':>8} {'-O1 [s]':>8} {'ratio':>6}  peak compiler memory so far")
        for src in large:
            t0, _ = time_compile(cc, src, "-O0", a.repeats)
            t1, peak = time_compile(cc, src, "-O1", a.repeats)
            print(f"{src.name:<22} {src.stat().st_size / 1e6:>5.1f} {t0:>8.1f} {t1:>8.1f} "
                  f"{t1 / t0:>5.1f}x  {peak:.0f} MB")
    cse_report(a.repeats)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def cse_report(repeats):
    """The pilot's Jacobian with and without CasADi's `cse`: size, -O0 compile, evaluation."""
    import casadi as ca
    import numpy as np
    from pilotbdft.analysis import native
    from pilotbdft.pilot.assembly import build_pilot_model
    eq = build_pilot_model().equations()
    args = [0.0, np.asarray(eq.x0, float), np.zeros(eq.u.numel()), np.asarray(eq.p_default, float)]
    print(f"{'full Jacobian':<22} {'instr.':>7} {'MB':>5} {'build [s]':>9} {'-O0 [s]':>8} {'eval [ms]':>10}")
    for cse in (False, True):
        t0 = time.perf_counter()
        fn = ca.Function("lin", [eq.t, eq.x, eq.u, eq.p],
                         [ca.jacobian(eq.xdot, eq.x), ca.jacobian(eq.xdot, eq.u)], {"cse": cse})
        build = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            gen = ca.CodeGenerator("lin.c", {"with_header": False})
            gen.add(fn)
            src = Path(gen.generate(tmp + os.sep))
            wall, _ = time_compile(native._compiler(), src, "-O0", repeats)
            subprocess.run([native._compiler(), "-O0", "-shared", "-fPIC", str(src), "-o",
                            f"{tmp}/lin.so"], check=True)
            lib = ca.external("lin", f"{tmp}/lin.so")
            lib(*args)
            t0 = time.perf_counter()
            for _ in range(200):
                lib(*args)
            ms = (time.perf_counter() - t0) / 200 * 1e3
            print(f"{'cse ' + ('on' if cse else 'off'):<22} {fn.n_instructions():>7} "
                  f"{src.stat().st_size / 1e6:>5.2f} {build:>9.2f} {wall:>8.1f} {ms:>10.3f}")


_PREPARE = """
import sys, time
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.analysis.activations.optimize import optimize_activations, prepare
pm = build_pilot_model()
prepare(pm, method="gradient")
if sys.argv[1:] == ["optimise"]:
    c = time.process_time()
    r = optimize_activations(pm, kp=1.25, alpha=5.0)
    print(time.process_time() - c, r.J, r.evaluations)
"""


def runtime_report(repeats):
    """One a0 optimisation (kp = 1.25, alpha = 5: the main job's longer one) with the
    adjoint library's units at -O0 (as a first run builds it), at -O1 (as `pilotbdft
    compile` does), all -O1 but the Jacobian jacF, -O1 for the functions under 0.3 MB of C
    only, and without jacF (CVODES then gets it from CasADi, through the adjoint
    function): CPU seconds, J and evaluations."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        real = __import__("pilotbdft.analysis.native", fromlist=["_compiler"])._compiler()
        wrapper = tmp / "cc.sh"      # keeps the sources of the library a first run compiles
        wrapper.write_text(f'#!/bin/sh\nfor a in "$@"; do case "$a" in *.c) cp "$a" {tmp}/;; '
                           f'esac; done\nexec {real} "$@"\n')
        wrapper.chmod(0o755)
        env = {**os.environ, "CC": str(wrapper), "PYTHONPATH": str(ROOT),
               "PILOTBDFT_CACHE_DIR": str(tmp / "first")}
        subprocess.run([sys.executable, "-c", _PREPARE], env=env, check=True, capture_output=True)
        lib = next((tmp / "first" / "native").glob("cvodes_*.so"))
        units = sorted(tmp.glob("cvodes_*.c"))
        jac = next(u for u in units if "int jacF(" in u.read_text())
        variants = {"-O0 (first run)": {u: "-O0" for u in units},
                    "-O1 (pilotbdft compile)": {u: "-O1" for u in units},
                    "-O1 but jacF at -O0": {u: "-O0" if u == jac else "-O1" for u in units},
                    "-O1 under 0.3 MB, else -O0": {u: "-O1" if u.stat().st_size < 300_000 else "-O0"
                                                   for u in units},
                    "-O0 without jacF": {u: "-O0" for u in units if u != jac}}
        for i, (name, levels) in enumerate(variants.items()):
            folder = tmp / f"variant{i}" / "native"
            folder.mkdir(parents=True)
            objs = []
            for u, level in levels.items():
                objs.append(str(u.with_suffix(f".{level[1:]}.o")))
                if not Path(objs[-1]).exists():
                    subprocess.run([real, level, "-fPIC", "-c", str(u), "-o", objs[-1]], check=True)
            subprocess.run([real, "-shared", "-fPIC", *objs, "-o", str(folder / lib.name)], check=True)
            variants[name] = {**env, "PILOTBDFT_CACHE_DIR": str(folder.parent)}
        now = datetime.datetime.now(datetime.timezone.utc)
        print(f"adjoint library at run time, {now:%Y-%m-%d %H:%M} UTC, load average "
              f"{os.getloadavg()[0]:.2f}; one a0 optimisation (kp=1.25, alpha=5), median of {repeats}")
        rows = {name: [] for name in variants}
        for _ in range(repeats):      # alternating, so that load changes hit every variant
            for name, venv in variants.items():
                out = subprocess.run([sys.executable, "-c", _PREPARE, "optimise"], env=venv,
                                     check=True, capture_output=True, text=True).stdout.split()
                rows[name].append((float(out[0]), float(out[1]), int(out[2])))
        for name, runs in rows.items():
            print(f"{name:<26} CPU {statistics.median(r[0] for r in runs):6.2f} s "
                  f"({min(r[0] for r in runs):.2f}-{max(r[0] for r in runs):.2f})  "
                  f"J {runs[0][1]:.6g}  {runs[0][2]} evaluations")
        print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
