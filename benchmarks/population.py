"""Benchmark of the population job: pilots x 20 frequencies, one setting (kp 0.5, alpha 1),
fixed a0 = 0.05 (no per-pilot optimisation), the cycle-integrator sweep as it is.

    python benchmarks/population.py                 # 4 pilots; ~5-10 min on 2 busy cores
    python benchmarks/population.py --pilots 2 --freqs 8

Part 1 (one process, inline): per pilot, the shared model (one compiled model whose data-file
quantities are symbolic parameters; compiled once) against the baseline of today's approach,
a model built, generated and compiled per pilot. Medians over pilots; ratio = baseline / ours.
Part 2: the job on a dask LocalCluster of 1 and 2 worker processes, one CasADi thread per
task, so the speed-up is that of pilots in parallel. Wall times include cluster start and
the per-worker compilation; the per-task time gives the extrapolation to 1000 pilots and to
larger clusters (on paper: ideal scaling of independent tasks, plus the measured overheads).
Machines are noisy (other jobs share the cores): compare ratios, run twice.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pilotbdft.analysis.population.envelopes import PilotTask, run_pilot, shared_runner  # noqa: E402
from pilotbdft.analysis.population.sampling import sample_population  # noqa: E402
from pilotbdft.analysis.steady.sweep import Setting  # noqa: E402
from pilotbdft.jobs.population import Execution, population_job  # noqa: E402

SETTING = Setting(0.5, 0.0, 1.0)
A0 = [0.05] * 16


def _rows(sample):
    return [{k: sample[k].values[i].item() for k in sample.data_vars if sample[k].dims == ("pilot",)}
            for i in range(sample.sizes["pilot"])]


def part1(sample, freqs):
    t0 = time.perf_counter()
    shared_runner(None, 1)
    t_compile = time.perf_counter() - t0
    times = {"shared": [], "per_pilot": []}
    gains = {}
    for i, row in enumerate(_rows(sample)):
        for mode in times:
            task = PilotTask(i, 0, row, SETTING, tuple(freqs), tuple(A0), threads=1,
                             shared_model=(mode == "shared"))
            res = run_pilot(task)
            if res["status"] != "ok":
                print(f"  pilot {i} {mode}: {res['status']} {res['message']}")
                continue
            times[mode].append(res["seconds"])
            gains[mode, i] = res["gain"]
    diffs = [np.max(np.abs(gains["shared", i] / gains["per_pilot", i] - 1))
             for i in range(sample.sizes["pilot"]) if ("shared", i) in gains and ("per_pilot", i) in gains]
    med = {k: statistics.median(v) for k, v in times.items() if v}
    print(f"part 1 ({len(freqs)} frequencies, 1 thread): shared model compiled once in {t_compile:.1f} s")
    print(f"  per pilot, median of {len(times['shared'])}: shared {med['shared']:.1f} s, "
          f"per-pilot model (baseline) {med['per_pilot']:.1f} s, ratio {med['per_pilot'] / med['shared']:.2f}")
    print(f"  largest relative gain difference shared vs per-pilot: {max(diffs):.1e}")
    return med["shared"]


def part2(sample, freqs, workers_list):
    walls, tasks = {}, {}
    for w in workers_list:
        out = Path(tempfile.mkdtemp(prefix=f"popbench{w}_"))
        t0 = time.perf_counter()
        ds = population_job(sample, [SETTING], freqs, out, a0=A0,
                            execution=Execution(workers=w, threads=1, progress=False))
        walls[w] = time.perf_counter() - t0
        sec = ds["seconds"].values[:, 0]
        tasks[w] = sec[np.isfinite(sec)]
        ok = int((ds["status"].values == 1).sum())
        print(f"part 2: LocalCluster {w} worker(s): {walls[w]:.1f} s wall for {sample.sizes['pilot']} pilots "
              f"+ nominal ({ok} ok); task time median {np.nanmedian(sec):.1f} s")
        shutil.rmtree(out, ignore_errors=True)
    return walls, tasks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pilots", type=int, default=4)
    ap.add_argument("--freqs", type=int, default=20)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--skip-part1", action="store_true")
    args = ap.parse_args(argv)
    freqs = np.geomspace(0.8, 8.0, args.freqs)
    sample = sample_population(args.pilots, seed=0)
    if not args.skip_part1:
        part1(sample, freqs)
    walls, tasks = part2(sample, freqs, [int(w) for w in args.workers.split(",")])
    ws = sorted(walls)
    if len(ws) > 1:
        print(f"  speed-up {ws[0]} -> {ws[-1]} workers: {walls[ws[0]] / walls[ws[-1]]:.2f} "
              f"(ideal {ws[-1] / ws[0]:.0f}; includes start-up and per-worker compilation)")
    # from the 1-worker run: per-pilot task time (median, the nominal pilot excluded) and the
    # fixed cost (cluster start, imports, compilation) = wall - sum of task times
    w1 = ws[0]
    per_task = float(np.median(tasks[w1]))
    fixed = max(0.0, walls[w1] - float(np.sum(tasks[w1])) - per_task)  # nominal task not in tasks
    print(f"extrapolation to 1000 pilots x {args.freqs} frequencies, one setting, from the "
          f"{w1}-worker run (per pilot {per_task:.1f} s, fixed cost {fixed:.0f} s), ideal scaling "
          f"of independent tasks:")
    for w in (1, 2, 8, 32, 128):
        t = fixed + 1000 * per_task / w
        print(f"  {w:4d} workers: {t / 60:7.1f} min" + ("  (this machine: 2 cores)" if w == 2 else ""))


if __name__ == "__main__":
    main()
