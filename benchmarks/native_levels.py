"""Compile time of the main job's native libraries at -O0 and -O1 (analysis.native).

    python benchmarks/native_levels.py [--repeats 2] [--cse-only]

Fills an empty native cache (a temporary PILOTBDFT_CACHE_DIR) as `pilotbdft compile` does,
through a compiler wrapper (the CC variable) that keeps a copy of every generated C source.
Then compiles each source over the size threshold (`native.LARGE_SOURCE_BYTES`) at -O0 and
at -O1, one compiler at a time, and prints the size, the median wall time and the peak
compiler memory of each, with the date and the load average. The run-time cost of the
quick level shows in `benchmarks/main_job.py` (the cold run on the cache an empty-cache run
left, against the one after `pilotbdft compile`). Also the pilot's full Jacobian built
with CasADi's common-subexpression elimination (`cse`), one of the issue's ways to shrink the
generated code: instructions, source size, compile time at -O0 and evaluation time against
the Jacobian without it.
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
    a = p.parse_args(argv)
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


if __name__ == "__main__":
    main()
