"""Unit cost of `pilotbdft population`: one (pilot, setting) task with optimised activations.

    python benchmarks/population_unit.py                  # 3 pilots, default 12 frequencies
    python benchmarks/population_unit.py --pilots 5 --freqs 0.8:8:12
    python benchmarks/population_unit.py --pilots 2 --baseline   # + each pilot on its own model

What a worker of `pilotbdft population` (without --a0) does per task, inline in this
process with one CasADi thread (a LocalCluster worker's setting on a 2-core machine with
2 workers): `run_pilot` on a sampled pilot at kp 0.5, alpha 1 (the command's default
setting) -- the pilot's numeric model (its poses), its a0 optimised by the gradient method
on the shared symbolic model (one J graph and one native adjoint library for every pilot,
`analysis.activations.shared`), the sweep over the frequencies on that model too. The
shared model, its sweep and its J are compiled once before the timing, by a warm-up pilot
(a worker does that once, not per task). Each pilot is also run with fixed a0 = 0.05
(what `population --a0 0.05` does per task): the difference is the optimisation's share
and the fixed run the sweep's, so the estimate can scale the sweep with the number of
frequencies. `--baseline` also runs each pilot on a model of its own (`--per-pilot-model`:
its own J graph and native library, compiled per pilot, as before issue 31 part 3) and
prints the largest difference of its a0 from the shared path's. Printed: per-pilot times,
their medians, the date and the load average before and after (the machine is shared: a
busy machine is slower, so record the load).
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


def _run(row, i, freqs, a0, shared=True):
    res = run_pilot(PilotTask(i, 0, row, SETTING, tuple(freqs), a0, threads=1, shared_model=shared))
    if res["status"] != "ok":
        print(f"  pilot {i} ({'fixed' if a0 else 'optimised'} a0): {res['status']} {res['message']}")
        return None
    return res


def _cost(row, a0):
    """J of eq. (59) at a0 on the pilot's own model (hard clip, the optimiser's defaults)."""
    from pilotbdft.analysis.activations.optimize import CostFunction
    from pilotbdft.analysis.population.sampling import build_pilot
    from pilotbdft.pilot.assembly import build_pilot_model
    return CostFunction(build_pilot_model(build_pilot(row)), SETTING.kp, SETTING.kv,
                        SETTING.alpha)(a0)


def _time(row, i, freqs, a0, shared=True):
    res = _run(row, i, freqs, a0, shared)
    return None if res is None else res["seconds"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pilots", type=int, default=3)
    ap.add_argument("--freqs", default="0.8:8:12", help="as `population --freqs` (its default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline", action="store_true",
                    help="also each pilot on a model of its own (its own compiled J)")
    args = ap.parse_args(argv)
    freqs = parse_freqs(args.freqs)
    load0 = os.getloadavg()
    start = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.perf_counter()
    shared_runner(None, 1)
    warm = _rows(sample_population(args.pilots + 1, seed=args.seed))[-1]   # not a timed pilot
    _run(warm, args.pilots, freqs, None)
    print(f"shared model, its sweep and its J compiled in {time.perf_counter() - t0:.1f} s "
          "(once per worker, not timed below; a warm-up pilot)", flush=True)
    times = {"optimised a0": [], "fixed a0": []}
    if args.baseline:
        times["optimised a0, own model"] = []
    for i, row in enumerate(_rows(sample_population(args.pilots, seed=args.seed))):
        res = _run(row, i, freqs, None)
        opt = None if res is None else res["seconds"]
        fix = _time(row, i, freqs, FIXED_A0)
        line = (f"  pilot {i}: optimised a0 {opt if opt is None else f'{opt:.1f} s'}, "
                f"fixed a0 {fix if fix is None else f'{fix:.1f} s'}")
        own = None
        if args.baseline:
            ref = _run(row, i, freqs, None, shared=False)
            own = None if ref is None else ref["seconds"]
            if ref is not None and res is not None:
                J_s, J_o = _cost(row, res["a0"]), _cost(row, ref["a0"])
                line += (f", own model {own:.1f} s (a0 differ by at most "
                         f"{max(abs(a - b) for a, b in zip(res['a0'], ref['a0'])):.1e}; J on the "
                         f"pilot's own model {J_s:.6g} shared, {J_o:.6g} own: {J_s / J_o - 1:+.1e})")
        print(line, flush=True)
        for key, v in (("optimised a0", opt), ("fixed a0", fix), ("optimised a0, own model", own)):
            if v is not None:
                times[key].append(v)
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items() if v}
    print(f"{start:%Y-%m-%d %H:%M} UTC, {len(freqs)} frequencies, 1 thread, "
          f"load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after, {os.cpu_count()} cores")
    for k, v in med.items():
        print(f"median per task, {k}: {v:.1f} s over {len(times[k])} pilots")
    if "optimised a0" in med and "fixed a0" in med:
        share = statistics.median(a - b for a, b in zip(times["optimised a0"], times["fixed a0"]))
        print(f"optimisation share (median difference): {share:.1f} s; "
              f"sweep per frequency (fixed a0): {med['fixed a0'] / len(freqs):.2f} s")


if __name__ == "__main__":
    main()
