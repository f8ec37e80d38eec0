"""Unit cost of `pilotbdft population`: one (pilot, setting) task with optimised activations.

    python benchmarks/population_unit.py                  # 3 pilots, default 12 frequencies
    python benchmarks/population_unit.py --pilots 5 --freqs 0.8:8:12

What a worker of `pilotbdft population` (without --a0) does per task, inline in this
process with one CasADi thread (a LocalCluster worker's setting on a 2-core machine with
2 workers): `run_pilot` on a sampled pilot at kp 0.5, alpha 1 (the command's default
setting) -- the pilot's model, its a0 optimised by the gradient method, the sweep over the
frequencies on the shared symbolic model. The shared model is compiled once before the
timing (a worker does that once, not per task). Each pilot is also run with fixed
a0 = 0.05 (what `population --a0 0.05` does per task): the difference is the optimisation's
share and the fixed run the sweep's, so the estimate can scale the sweep with the number
of frequencies. Printed: per-pilot times, their medians, the date and the load average
before and after (the machine is shared: a busy machine is slower, so record the load).
"""
from __future__ import annotations

import argparse
import datetime
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pilotbdft.analysis.population.envelopes import PilotTask, run_pilot, shared_runner  # noqa: E402
from pilotbdft.analysis.population.sampling import sample_population  # noqa: E402
from pilotbdft.analysis.steady.marching import parse_freqs  # noqa: E402
from pilotbdft.analysis.steady.sweep import Setting  # noqa: E402

SETTING = Setting(0.5, 0.0, 1.0)   # `pilotbdft population`'s default --kp and --alpha
FIXED_A0 = (0.05,) * 16


def _rows(sample):
    return [{k: sample[k].values[i].item() for k in sample.data_vars if sample[k].dims == ("pilot",)}
            for i in range(sample.sizes["pilot"])]


def _time(row, i, freqs, a0):
    res = run_pilot(PilotTask(i, 0, row, SETTING, tuple(freqs), a0, threads=1, shared_model=True))
    if res["status"] != "ok":
        print(f"  pilot {i} ({'fixed' if a0 else 'optimised'} a0): {res['status']} {res['message']}")
        return None
    return res["seconds"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pilots", type=int, default=3)
    ap.add_argument("--freqs", default="0.8:8:12", help="as `population --freqs` (its default)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    freqs = parse_freqs(args.freqs)
    load0 = os.getloadavg()
    start = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.perf_counter()
    shared_runner(None, 1)
    print(f"shared model compiled in {time.perf_counter() - t0:.1f} s (once per worker, not timed below)")
    times = {"optimised": [], "fixed": []}
    for i, row in enumerate(_rows(sample_population(args.pilots, seed=args.seed))):
        opt, fix = _time(row, i, freqs, None), _time(row, i, freqs, FIXED_A0)
        print(f"  pilot {i}: optimised a0 {opt if opt is None else f'{opt:.1f} s'}, "
              f"fixed a0 {fix if fix is None else f'{fix:.1f} s'}", flush=True)
        for key, v in (("optimised", opt), ("fixed", fix)):
            if v is not None:
                times[key].append(v)
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items() if v}
    print(f"{start:%Y-%m-%d %H:%M} UTC, {len(freqs)} frequencies, 1 thread, "
          f"load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after, {os.cpu_count()} cores")
    for k, v in med.items():
        print(f"median per task, {k} a0: {v:.1f} s over {len(times[k])} pilots")
    if len(med) == 2:
        print(f"optimisation share (median difference): "
              f"{statistics.median(a - b for a, b in zip(times['optimised'], times['fixed'])):.1f} s; "
              f"sweep per frequency (fixed a0): {med['fixed'] / len(freqs):.2f} s")


if __name__ == "__main__":
    main()
