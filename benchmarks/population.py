"""Benchmark of the population job: pilots x 20 frequencies, one setting (kp 0.5, alpha 1),
fixed a0 = 0.05 (no per-pilot optimisation), the cycle-integrator sweep as it is.

    python benchmarks/population.py                 # 4 pilots; ~5-10 min on 2 busy cores
    python benchmarks/population.py --pilots 2 --freqs 8
    python benchmarks/population.py --only-marginal  # the marginal cost alone, ~2-5 min
    python benchmarks/population.py --cluster 4,44   # 1000 pilots on 2 workers, measured
    python benchmarks/population.py --only-marginal --a0 optimised --marginal 1,3 --repeats 1

Part 0, the marginal cost of one more pilot (issue 31: <= 3x one sweep, and 1000 pilots x
20 frequencies at fixed a0 in <= 15 min on 2 cores): the job inline (`scheduler="inline"`,
one CasADi thread, as one of 2 workers on 2 cores runs it) with n1 and n2 pilots (--marginal,
default 2,6; each + the nominal pilot) after a warm-up job that compiles the shared model;
marginal = (t(n2) - t(n1)) / (n2 - n1), median over --repeats, against one sweep of the
nominal pilot at the same setting (`SweepRunner.run` on its own model, built and compiled
before timing, one thread; repeated, so what depends on its point is kept; and at a new
point, a0 moved by 1e-3, where its operating point, reduction and leaf are found anew, as for
a new pilot); and 1000 x marginal / 2 for 2 cores. The jobs and the new-point sweep run on a
fresh cache folder with the machine's native code linked in (`_nothing_kept`): the same
pilots recur in each repeat, and no point of an earlier one is kept. Then the marginal pilot's
time by part (equilibrium, harmonic-balance setup and frequencies, store writes, ...).
With `--a0 optimised` the jobs optimise a0 per pilot (eq. 59, the gradient method at its
defaults) on the shared model's one J graph and native library (compiled by the warm-up
job), and the parts include that optimisation.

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
import contextlib
import datetime
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as the CLI sets before NumPy loads
import numpy as np  # noqa: E402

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


# where a task's time goes: (label, module, owner, attribute); the equilibrium includes
# the operating point's first search (param_vector), the HB setup the pilot's reduction
PARTS = (("data document and scaling", "pilotbdft.analysis.population.envelopes", None, "_params"),
         ("equilibrium (operating point, settle)", "pilotbdft.analysis.steady.sweep", "SweepRunner", "equilibrium"),
         ("harmonic balance: setup per pilot", "pilotbdft.analysis.steady.periodic", "PeriodicProblem", "__init__"),
         ("harmonic balance: the frequencies", "pilotbdft.analysis.steady.periodic", "PeriodicProblem", "solve"),
         ("marched frequencies", "pilotbdft.analysis.steady.marching", None, "steady_states"),
         ("store writes", "pilotbdft.jobs.population", None, "_write"),
         ("a0 optimisation (shared model)", "pilotbdft.analysis.activations.optimize", None,
          "optimize_pilot"))


class _Parts:
    """Seconds spent in each of PARTS while open (wrappers around them, ~1 us a call)."""

    def __init__(self):
        self.seconds = dict.fromkeys([p[0] for p in PARTS], 0.0)

    def __enter__(self):
        import functools
        import importlib
        self._undo = []
        for label, mod, owner, attr in PARTS:
            obj = importlib.import_module(mod)
            obj = getattr(obj, owner) if owner else obj
            f = getattr(obj, attr)

            def timed(*a, _f=f, _label=label, **k):
                t0 = time.perf_counter()
                try:
                    return _f(*a, **k)
                finally:
                    self.seconds[_label] += time.perf_counter() - t0
            setattr(obj, attr, functools.wraps(f)(timed))
            self._undo.append((obj, attr, f))
        return self

    def __exit__(self, *exc):
        for obj, attr, f in reversed(self._undo):
            setattr(obj, attr, f)


@contextlib.contextmanager
def _nothing_kept():
    """A fresh cache folder, its native/ the machine's: compiled code stays (it is per
    machine), but no operating point, A, B or leaf of an earlier run is kept, so every
    pilot's point is solved as in a first population run (the same pilots recur in every
    repeat and in every run of this script: `sample_population(n, seed=1)`)."""
    from pilotbdft.analysis.native import cache_dir
    native = cache_dir()
    native.mkdir(parents=True, exist_ok=True)
    before = os.environ.get("PILOTBDFT_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="popcache_") as d:
        os.symlink(native, Path(d) / "native")
        os.environ["PILOTBDFT_CACHE_DIR"] = d
        try:
            yield
        finally:
            if before is None:
                os.environ.pop("PILOTBDFT_CACHE_DIR", None)
            else:
                os.environ["PILOTBDFT_CACHE_DIR"] = before


def _inline_job(n, freqs, a0=A0):
    """(wall seconds, CPU seconds, wall seconds per part) of the inline population job on
    n sampled pilots (+ the nominal); a0 None: optimised per pilot."""
    out = Path(tempfile.mkdtemp(prefix=f"popmarg{n}_"))
    try:
        with _nothing_kept(), _Parts() as parts:
            t0, c0 = time.perf_counter(), time.process_time()
            population_job(sample_population(n, seed=1), [SETTING], freqs, out, a0=a0,
                           execution=Execution(scheduler="inline", threads=1, progress=False))
            return time.perf_counter() - t0, time.process_time() - c0, parts.seconds
    finally:
        shutil.rmtree(out, ignore_errors=True)


def part0(freqs, sizes, repeats, a0=A0):
    """The marginal cost per pilot against one sweep; prints it with the date and load
    (a0 None: optimised per pilot in the jobs)."""
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    _inline_job(1, freqs, a0)                                    # compiles the shared model
    warm = time.perf_counter() - t0
    runner = SweepRunner(build_pilot_model(), SweepOptions(threads=1))
    runner.run(SETTING, list(freqs), A0)                         # compiles, not timed
    sweeps, fresh, marginal, parts, cpu_sweeps, cpu_marginal = [], [], [], [], [], []
    n1, n2 = sizes
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        runner.run(SETTING, list(freqs), A0)
        sweeps.append(time.perf_counter() - t0)
        cpu_sweeps.append(time.process_time() - c0)
        # the same sweep at a point of its own, as a new pilot's: a0 moved by 1e-3 per
        # repeat, so its operating point, reduction and leaf are found anew (nothing kept)
        with _nothing_kept():
            t0 = time.perf_counter()
            runner.run(SETTING, list(freqs), [A0[0] + 1e-3 * (len(fresh) + 1)] * len(A0))
            fresh.append(time.perf_counter() - t0)
        (t1, c1, p1), (t2, c2, p2) = _inline_job(n1, freqs, a0), _inline_job(n2, freqs, a0)
        marginal.append((t2 - t1) / (n2 - n1))
        cpu_marginal.append((c2 - c1) / (n2 - n1))
        parts.append({k: (p2[k] - p1[k]) / (n2 - n1) for k in p1})
    sweep, marg = statistics.median(sweeps), statistics.median(marginal)
    cpu_sweep, cpu_marg = statistics.median(cpu_sweeps), statistics.median(cpu_marginal)
    print(f"part 0, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, load average "
          f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after; {len(freqs)} frequencies, "
          f"{'a0 fixed' if a0 is not None else 'a0 optimised per pilot (shared model)'}, "
          f"inline, 1 thread; medians of {repeats}:")
    print(f"  warm-up job (1 pilot + nominal, shared model compiled): {warm:.1f} s")
    new = statistics.median(fresh)
    print(f"  one sweep of the nominal pilot: {sweep:.2f} s ({min(sweeps):.2f}-{max(sweeps):.2f}) "
          f"repeated (its point kept); at a new point (a0 + k 1e-3): {new:.2f} s "
          f"({min(fresh):.2f}-{max(fresh):.2f})")
    print(f"  marginal cost per pilot, (t({n2}) - t({n1})) / {n2 - n1}: {marg:.2f} s "
          f"({min(marginal):.2f}-{max(marginal):.2f}) = {marg / sweep:.1f}x the repeated sweep, "
          f"{marg / new:.1f}x the sweep at a new point" + (" (goal <= 3x)" if a0 is not None else ""))
    print(f"  1000 pilots on 2 cores at that cost: {1000 * marg / 2 / 60:.1f} min"
          + (" (goal <= 15 min)" if a0 is not None else " (issue 31: measure and report)"))
    print(f"  in CPU time (less sensitive to the load): sweep {cpu_sweep:.2f} s, marginal pilot "
          f"{cpu_marg:.2f} s = {cpu_marg / cpu_sweep:.1f}x; 1000 pilots on 2 idle cores "
          f"{1000 * cpu_marg / 2 / 60:.1f} min")
    print("  where the marginal pilot's time goes (median over repeats, s):")
    for k in parts[0]:
        print(f"    {k:40s} {statistics.median(p[k] for p in parts):6.2f}")
    rest = statistics.median(m - sum(p.values()) for m, p in zip(marginal, parts))
    print(f"    {'the rest (pose, bookkeeping)':40s} {rest:6.2f}")
    return marg, sweep


def part3(freqs, sizes, workers):
    """1000 pilots on a LocalCluster, measured: the job at n1 and n2 pilots (+ nominal) on
    `workers` workers, one CasADi thread each; per added pilot (t(n2) - t(n1)) / (n2 - n1)
    (cluster start and the per-worker model cancel), times 1000."""
    load0 = os.getloadavg()[0]
    walls = {}
    for n in sizes:
        out = Path(tempfile.mkdtemp(prefix=f"popcluster{n}_"))
        try:
            with _nothing_kept():   # set before the workers start: they inherit it
                t0 = time.perf_counter()
                ds = population_job(sample_population(n, seed=1), [SETTING], freqs, out, a0=A0,
                                    execution=Execution(workers=workers, threads=1, progress=False))
                walls[n] = time.perf_counter() - t0
            ok = int((ds["status"].values == 1).sum())
        finally:
            shutil.rmtree(out, ignore_errors=True)
        print(f"part 3: LocalCluster of {workers} workers, {n} pilots + nominal ({ok} ok): "
              f"{walls[n]:.1f} s wall")
    n1, n2 = sizes
    per = (walls[n2] - walls[n1]) / (n2 - n1)
    print(f"  {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, load average "
          f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after: {per:.2f} s wall per added pilot; "
          f"1000 pilots x {len(freqs)} frequencies: {(walls[n1] + (1000 - n1) * per) / 60:.1f} min "
          f"(goal <= 15 min)")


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
    ap.add_argument("--marginal", default="2,6", help="n1,n2 pilots of part 0")
    ap.add_argument("--repeats", type=int, default=3, help="of part 0")
    ap.add_argument("--only-marginal", action="store_true", help="part 0 alone")
    ap.add_argument("--a0", choices=("fixed", "optimised"), default="fixed",
                    help="part 0: a0 = 0.05 for every pilot, or optimised per pilot")
    ap.add_argument("--cluster", help="n1,n2: part 3 alone, 1000 pilots measured on a "
                    "LocalCluster of --cluster-workers (default 2) workers")
    ap.add_argument("--cluster-workers", type=int, default=2)
    args = ap.parse_args(argv)
    freqs = np.geomspace(0.8, 8.0, args.freqs)
    sizes = tuple(int(n) for n in args.marginal.split(","))
    if len(sizes) != 2 or not 0 < sizes[0] < sizes[1]:
        ap.error("--marginal takes n1,n2 with 0 < n1 < n2")
    if args.cluster:
        part3(freqs, tuple(int(n) for n in args.cluster.split(",")), args.cluster_workers)
        return
    part0(freqs, sizes, max(1, args.repeats), A0 if args.a0 == "fixed" else None)
    if args.only_marginal:
        return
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
