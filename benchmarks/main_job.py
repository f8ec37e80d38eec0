"""The README's timings: the main job cold and rerun, as a user runs it.

    python benchmarks/main_job.py [--repeats 1]

Runs `pilotbdft bdft --out DIR` (two settings with activations from eq. (59), the bare
stick, 20 frequencies, plots) as a subprocess in a fresh folder (cold: nothing stored),
then the same command again in the same folder (rerun: every unit from the result store),
and the linear preview (`--linear`) in a fresh folder. Prints each wall time (median over
repeats) and the ratios cold / rerun and cold / linear, with the date, against the goals
of issue "Periodic steady state at the physical limit" (cold <= 10 s, rerun <= 2 s).
Machines are noisy: compare ratios, not seconds.
"""
from __future__ import annotations

import argparse
import datetime
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(args) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pilotbdft", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"pilotbdft {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return wall


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=1)
    a = p.parse_args(argv)
    cold, rerun, linear = [], [], []
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory() as d:
            cold.append(_run(["bdft", "--out", d]))
            rerun.append(_run(["bdft", "--out", d]))
        with tempfile.TemporaryDirectory() as d:
            linear.append(_run(["bdft", "--linear", "--out", d]))
    c, r, li = (statistics.median(v) for v in (cold, rerun, linear))
    print(f"main job, {datetime.date.today()}, {os.cpu_count()} cores, median of {a.repeats}")
    print(f"{'figure':<44} {'wall [s]':>9} {'goal':>8} verdict")
    for name, v, goal in (("pilotbdft bdft, cold (a0 optimised, 3 sweeps)", c, 10.0),
                          ("pilotbdft bdft, rerun (all from the store)", r, 2.0),
                          ("pilotbdft bdft --linear, cold", li, None)):
        verdict = "" if goal is None else ("PASS" if v <= goal else "FAIL")
        print(f"{name:<44} {v:>9.2f} {'' if goal is None else f'<= {goal:g}':>8} {verdict}")
    print(f"ratios: cold / rerun {c / r:.1f}x, cold / linear preview {c / li:.1f}x")


if __name__ == "__main__":
    main()
