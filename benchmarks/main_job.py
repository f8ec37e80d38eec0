"""The README's timings: the main job cold and rerun, as a user runs it.

    python benchmarks/main_job.py [--repeats 3] [--empty-cache 1]
    python benchmarks/main_job.py --timeline

Runs `pilotbdft bdft --out DIR` (two settings with activations from eq. (59), the bare
stick, 20 frequencies, plots) as a subprocess in a fresh folder (cold: a new process,
nothing stored, the native cache as the machine has it), then the same command again in the
same folder (rerun: every unit from the result store), and the linear preview (`--linear`)
in a fresh folder. With `--empty-cache N` (default 1; 0 skips it) also, N times, the first
run on an empty native cache: a fresh XDG_CACHE_HOME in a temporary folder
(PILOTBDFT_CACHE_DIR unset), so every native function the job needs compiles, then a second
cold run on the cache that run left (fresh result store): later runs must not depend on the
first; then `pilotbdft compile` on that cache (every library at -O1) and a cold run on it. After each empty-cache run, any process still running whose command line names that
temporary folder (a compiler left behind) is counted and reported. Prints a table of each
figure (median over repeats, with the spread) against its goal (issue "Periodic steady state
at the physical limit": cold <= 10 s, rerun <= 2 s on 2 cores; issue 31: an empty-cache run
<= 15 s on an idle 2-core machine; the linear preview has no stated goal), the ratios,
where the cold run's optimiser time went (from the store), and the load average before and
after, with the date. Machines are noisy, and other work shares this one: read the load
average with the seconds. `--timeline` runs only one empty-cache job and prints each of its
stderr lines (compiles started and done, progress) with the time, the CPU of its process
tree so far and the cores it used since the line before, then the CPU by process name.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _proc import children_cpu, run_timed  # noqa: E402  (a sibling of this script)
# s: issue "Periodic steady state ..." (cold, rerun) and issue 31 (empty native cache)
GOALS = {"cold": 10.0, "rerun": 2.0, "linear": None, "empty": 15.0, "after_empty": 10.0,
         "compile": None, "after_compile": 10.0}
LABELS = {"cold": "pilotbdft bdft, cold (a0 optimised, 3 sweeps)",
          "rerun": "pilotbdft bdft, rerun (all from the store)",
          "linear": "pilotbdft bdft --linear, cold",
          "empty": "pilotbdft bdft, empty native cache (compiles)",
          "after_empty": "  then cold on the cache it left",
          "compile": "  then pilotbdft compile (-O1 of everything)",
          "after_compile": "  then cold on the -O1 cache"}


def _run(args, cpu=None, cache=None) -> float:
    """Wall time of one run (its CPU time, user + system, appended to `cpu`); `cache`: a
    folder to use as XDG_CACHE_HOME (PILOTBDFT_CACHE_DIR unset), i.e. its own native cache."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if cache is not None:
        env.pop("PILOTBDFT_CACHE_DIR", None)
        env["XDG_CACHE_HOME"] = str(cache)
    return run_timed([sys.executable, "-m", "pilotbdft", *args], ROOT, env, cpu)


def _optimiser_times(folder):
    """(label, evaluations, wall s) of every a0 the cold run optimised, from its store."""
    with sqlite3.connect(Path(folder) / "results.sqlite") as db:
        rows = [json.loads(r) for (r,) in db.execute("SELECT record FROM units WHERE kind='a0'")]
    return [(f"kp={r['settings']['kp']:g}, alpha={r['settings']['alpha']:g}", r["evaluations"],
             r["wall_time_s"]) for r in rows]


def _left_behind(folder) -> int:
    """Processes still running whose command line names `folder` (none should)."""
    n = 0
    for proc in Path("/proc").iterdir():
        try:
            n += (proc.name.isdigit() and int(proc.name) != os.getpid()
                  and str(folder).encode() in (proc / "cmdline").read_bytes())
        except OSError:
            continue
    return n


def _libraries(cache) -> int:
    """Compiled libraries in the native cache below `cache`."""
    return sum(1 for f in Path(cache).rglob("*") if f.suffix in (".so", ".dylib", ".dll"))


def measure_empty(repeats):
    """The empty-cache run and the cold run after it: ({figure: [s]}, {CPU s, left-behind
    processes, libraries in the cache after each run})."""
    times = {"empty": [], "after_empty": [], "compile": [], "after_compile": []}
    extra = {"empty_cpu": [], "after_cpu": [], "left_behind": [], "libraries": []}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as d:
            times["empty"].append(_run(["bdft", "--out", d], extra["empty_cpu"], cache=cache))
            extra["left_behind"].append(_left_behind(cache))
            n_first = _libraries(cache)
            with tempfile.TemporaryDirectory() as d2:
                times["after_empty"].append(_run(["bdft", "--out", d2], extra["after_cpu"], cache=cache))
            extra["libraries"].append((n_first, _libraries(cache)))
            times["compile"].append(_run(["compile"], cache=cache))
            with tempfile.TemporaryDirectory() as d3:
                times["after_compile"].append(_run(["bdft", "--out", d3], cache=cache))
    return times, extra


TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _tree_cpu(root: int, seen: dict) -> None:
    """Update `seen` {pid: (command name, CPU s)} with every live descendant of `root`
    (and root itself), from /proc (user + system of each process's own threads)."""
    parents, stats = {}, {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            text = (proc / "stat").read_text()
        except OSError:
            continue
        name, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:].split()
        parents[int(proc.name)] = int(rest[1])
        stats[int(proc.name)] = (name, (int(rest[11]) + int(rest[12])) / TICK)
    for pid in stats:
        up = pid
        while up not in (root, 0, 1) and up in parents:
            up = parents[up]
        if up == root:
            seen[pid] = stats[pid]


def timeline(args=("bdft",)) -> None:
    """One empty-cache main job: each stderr line (compiles started and done, progress)
    with its time, the CPU of the job's process tree so far (the Python process and its
    compilers, sampled every 0.2 s from /proc) and the cores in use since the line
    before; then the CPU by process name."""
    import threading
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_CACHE_HOME": cache}
        env.pop("PILOTBDFT_CACHE_DIR", None)
        load, c0 = os.getloadavg()[0], children_cpu()
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "pilotbdft", *args, "--out", d], cwd=ROOT,
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        seen, lines = {}, []

        def sample():
            while proc.poll() is None:
                _tree_cpu(proc.pid, seen)
                time.sleep(0.2)
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        for line in proc.stderr:
            lines.append((time.perf_counter() - t0, sum(c for _, c in seen.values()), line.rstrip()))
        proc.wait()
        sampler.join()
        wall = time.perf_counter() - t0
        total = children_cpu() - c0
    now = datetime.datetime.now(datetime.timezone.utc)
    print(f"empty-cache timeline, {now:%Y-%m-%d %H:%M} UTC, {os.cpu_count()} cores, load "
          f"average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    print(f"{'t [s]':>6} {'CPU [s]':>7} {'cores':>5}  line")
    t_prev, c_prev = 0.0, 0.0
    for t, c, line in lines:
        if ": 0 eval" in line or " 0/" in line:
            continue
        cores = (c - c_prev) / (t - t_prev) if t > t_prev else 0.0
        print(f"{t:>6.2f} {c:>7.1f} {cores:>5.2f}  {line.replace('pilotbdft: ', '')[:110]}")
        t_prev, c_prev = t, c
    by_name = {}
    for name, c in seen.values():
        by_name[name] = by_name.get(name, 0.0) + c
    print(f"wall {wall:.2f} s, CPU {total:.1f} s (user + system, from the kernel); sampled by "
          "process: " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(by_name.items(), key=lambda kv: -kv[1])))


def measure(repeats):
    """Wall times {figure: [s, ...]}, the optimiser's share of each cold run, load averages."""
    times = {k: [] for k in ("cold", "rerun", "linear")}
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
    med = {k: statistics.median(v) for k, v in times.items() if k in LABELS and v}
    now = datetime.datetime.now(datetime.timezone.utc)
    print(f"main job, {now:%Y-%m-%d %H:%M} UTC, {os.cpu_count()} cores, median of {repeats}; "
          f"load average (1 min) {loads[0][0]:.2f} before, "
          f"{max(lo[0] for lo in loads[1:]):.2f} at most after a repeat")
    print(f"{'figure':<46} {'median [s]':>10} {'range [s]':>13} {'goal':>8}  verdict")
    for k, label in LABELS.items():
        if not times.get(k):
            continue
        goal, v = GOALS[k], times[k]
        verdict = "no goal stated" if goal is None else ("PASS" if med[k] <= goal else "FAIL")
        print(f"{label:<46} {med[k]:>10.2f} {min(v):>6.2f}-{max(v):<6.2f} "
              f"{'' if goal is None else f'<= {goal:g}':>8}  {verdict}")
    for key, label in (("cold_cpu", "  cold run"), ("empty_cpu", "  empty-cache run"),
                       ("after_cpu", "  the cold run after it")):
        if cpu := times.get(key):
            print(f"{label + ', CPU time (user + system)':<46} {statistics.median(cpu):>10.2f} "
                  f"{min(cpu):>6.2f}-{max(cpu):<6.2f}  (on a shared machine CPU varies less than wall)")
    if "left_behind" in times:
        print(f"  processes left running after an empty-cache run (naming its cache): "
              f"{times['left_behind']}; libraries in that cache after it and after the next "
              f"run: {times['libraries']}")
    print(f"ratios: cold / rerun {med['cold'] / med['rerun']:.1f}x, "
          f"cold / linear preview {med['cold'] / med['linear']:.1f}x"
          + (f", empty cache / cold {med['empty'] / med['cold']:.1f}x" if "empty" in med else ""))
    for label in dict.fromkeys(lab for run in optimiser for lab, _, _ in run):
        evals = [e for run in optimiser for lab, e, _ in run if lab == label]
        walls = [w for run in optimiser for lab, _, w in run if lab == label]
        print(f"  cold run, a0 for {label}: {statistics.median(evals):g} evaluations, "
              f"{statistics.median(walls):.1f} s (median; settings run in parallel)")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--empty-cache", type=int, default=1, metavar="N",
                   help="empty-native-cache runs (each compiles; 0: none)")
    p.add_argument("--timeline", action="store_true",
                   help="only one empty-cache run, line by line with the CPU in use")
    a = p.parse_args(argv)
    if a.timeline:
        timeline()
        return
    times, optimiser, loads = measure(a.repeats)
    if a.empty_cache > 0:
        empty, extra = measure_empty(a.empty_cache)
        times.update(empty)
        times.update(extra)
        loads.append(os.getloadavg())
    report(times, optimiser, loads, a.repeats)


if __name__ == "__main__":
    main()
