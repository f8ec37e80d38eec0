"""The README's timings: the main job cold and rerun, as a user runs it.

    python benchmarks/main_job.py [--repeats 3]

Runs `pilotbdft bdft --out DIR` (two settings with activations from eq. (59), the bare
stick, 20 frequencies, plots) as a subprocess in a fresh folder (cold: nothing stored, no
process-level caches), then the same command again in the same folder (rerun: every unit
from the result store), and the linear preview (`--linear`) in a fresh folder. Prints a
table of each figure (median over repeats, with the spread) against its goal from issue
"Periodic steady state at the physical limit" (cold <= 10 s, rerun <= 2 s on 2 cores; the
linear preview has no stated goal), the ratios cold / rerun and cold / linear, where the
cold run's optimiser time went (from the store), and the load average before and after,
with the date. Machines are noisy, and other work shares this one: read the load average
with the seconds.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"cold": 10.0, "rerun": 2.0, "linear": None}   # s, issue "Periodic steady state ..."
LABELS = {"cold": "pilotbdft bdft, cold (a0 optimised, 3 sweeps)",
          "rerun": "pilotbdft bdft, rerun (all from the store)",
          "linear": "pilotbdft bdft --linear, cold"}


def _cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _run(args, cpu=None) -> float:
    """Wall time of one run (its CPU time, user + system, appended to `cpu`)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0, c0 = time.perf_counter(), _cpu()
    done = subprocess.run([sys.executable, "-m", "pilotbdft", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(_cpu() - c0)
    if done.returncode != 0:
        raise SystemExit(f"pilotbdft {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return wall


def _optimiser_times(folder):
    """(label, evaluations, wall s) of every a0 the cold run optimised, from its store."""
    with sqlite3.connect(Path(folder) / "results.sqlite") as db:
        rows = [json.loads(r) for (r,) in db.execute("SELECT record FROM units WHERE kind='a0'")]
    return [(f"kp={r['settings']['kp']:g}, alpha={r['settings']['alpha']:g}", r["evaluations"],
             r["wall_time_s"]) for r in rows]


def measure(repeats):
    """Wall times {figure: [s, ...]}, the optimiser's share of each cold run, load averages."""
    times = {k: [] for k in GOALS}
    optimiser, loads, times["cold_cpu"] = [], [os.getloadavg()], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            times["cold"].append(_run(["bdft", "--out", d], times["cold_cpu"]))
            optimiser.append(_optimiser_times(d))
            times["rerun"].append(_run(["bdft", "--out", d]))
        with tempfile.TemporaryDirectory() as d:
            times["linear"].append(_run(["bdft", "--linear", "--out", d]))
        loads.append(os.getloadavg())
    return times, optimiser, loads


def report(times, optimiser, loads, repeats):
    """The table of figures against goals, the ratios and the optimiser's share."""
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"main job, {datetime.date.today()}, {os.cpu_count()} cores, median of {repeats}; "
          f"load average (1 min) {loads[0][0]:.2f} before, "
          f"{max(lo[0] for lo in loads[1:]):.2f} at most after a repeat")
    print(f"{'figure':<46} {'median [s]':>10} {'range [s]':>13} {'goal':>8}  verdict")
    for k, label in LABELS.items():
        goal, v = GOALS[k], times[k]
        verdict = "no goal stated" if goal is None else ("PASS" if med[k] <= goal else "FAIL")
        print(f"{label:<46} {med[k]:>10.2f} {min(v):>6.2f}-{max(v):<6.2f} "
              f"{'' if goal is None else f'<= {goal:g}':>8}  {verdict}")
    cpu = times["cold_cpu"]
    print(f"{'  cold run, CPU time (user + system)':<46} {statistics.median(cpu):>10.2f} "
          f"{min(cpu):>6.2f}-{max(cpu):<6.2f}  (on a shared machine CPU varies less than wall)")
    print(f"ratios: cold / rerun {med['cold'] / med['rerun']:.1f}x, "
          f"cold / linear preview {med['cold'] / med['linear']:.1f}x")
    for label in dict.fromkeys(lab for run in optimiser for lab, _, _ in run):
        evals = [e for run in optimiser for lab, e, _ in run if lab == label]
        walls = [w for run in optimiser for lab, _, w in run if lab == label]
        print(f"  cold run, a0 for {label}: {statistics.median(evals):g} evaluations, "
              f"{statistics.median(walls):.1f} s (median; settings run in parallel)")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args(argv)
    report(*measure(a.repeats), a.repeats)


if __name__ == "__main__":
    main()
