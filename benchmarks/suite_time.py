"""The default test suite's wall time: on pytest-xdist's workers against one process.

    python benchmarks/suite_time.py [--repeats 1] [--no-serial]

Runs ``python -m pytest -q`` (the README's test command without the install: the project's
addopts, one worker per core, at most 4) and ``python -m pytest -q -n 0`` (serial), each in
a fresh process from the repository root, on the machine's cache as it is (native code
compiled once per machine: run the suite once before on a new machine). Prints the date,
the cores and the load, each mode's median wall time with its range and pytest's own
counts, and the ratio serial / parallel: what the xdist dependency of the test extra buys.
A failing suite ends the benchmark: the time of a failed run means nothing.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUMMARY = re.compile(r"^=*\s*(?P<counts>\d+ passed.*?) in [\d.]+s", re.M)


def _suite(extra) -> tuple:
    """(wall seconds, pytest's counts) of one run of the default suite."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *extra],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"pytest {' '.join(extra)} failed:\n{done.stdout[-3000:]}")
    found = SUMMARY.search(done.stdout)
    return wall, found["counts"] if found else "(no summary line)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-serial", action="store_true", help="only the parallel run")
    a = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"test suite, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"{os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"median of {a.repeats}")
    modes = [("parallel (addopts: -n auto, at most 4)", [])]
    if not a.no_serial:
        modes.append(("serial (-n 0)", ["-n", "0"]))
    medians = {}
    for label, extra in modes:
        runs = [_suite(extra) for _ in range(a.repeats)]
        walls = [w for w, _ in runs]
        medians[label] = statistics.median(walls)
        print(f"  {label:<40} {medians[label]:7.1f} s  ({min(walls):.1f}-{max(walls):.1f})  "
              f"{runs[-1][1]}")
    if len(medians) == 2:
        parallel, serial = medians.values()
        print(f"ratio serial / parallel: {serial / parallel:.2f}x; load average after "
              f"{os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
