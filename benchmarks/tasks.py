"""Wall time of the tasks job (`pilotbdft tasks`), against a baseline measured in the same run.

Times (a) one evaluation of a task cost on the linear pilot (Lyapunov H2 of the Pade-form
pilot with the sourced reflex delay; the median of `--repeats`), the job's unit of work,
and (b) the whole job with its defaults (three tasks, the effort weight and 10x either way,
the harmonic-balance checks), written to a temporary folder. Prints both, the ratio (how
many cost evaluations' worth the job costs) and whether it stays within "a few minutes"
(300 s). With `--gradients` it times instead the three tasks' searches at the tonic floor
(`optimize_task`, one c) with the exact adjoint gradient and with finite differences (the
former method), and prints the speed-up and how far apart the optima are. Usage:

    python benchmarks/tasks.py [--repeats 5] [--no-check] [--gradients]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# as the CLI does (cli.main): OpenBLAS threads on a shared 2-core machine spin against the
# other processes (this benchmark with threaded BLAS: over 7x the CPU time of the CLI run)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pilotbdft.analysis.tasks.cost import C_MIN, TaskPilot  # noqa: E402
from pilotbdft.analysis.tasks.optimize import TASKS, TaskOptions, optimize_task  # noqa: E402
from pilotbdft.jobs.tasks import TasksOptions, run_tasks  # noqa: E402
from pilotbdft.pilot.assembly import ModelOptions, build_pilot_model  # noqa: E402
from pilotbdft.pilot.params import reflex_latency  # noqa: E402

BUDGET_S = 300.0   # "a few minutes on 2 cores" (issue 27)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-check", action="store_true", help="job without the HB checks")
    ap.add_argument("--gradients", action="store_true",
                    help="time the searches with exact against finite-difference gradients")
    a = ap.parse_args(argv)
    pm = build_pilot_model(options=ModelOptions(reflex_delay=reflex_latency()))
    tp = TaskPilot(pm.pade())
    if a.gradients:
        return _gradients(tp)
    tp.cost("position", (1.0, 0.5, C_MIN))   # warm: node and functions built
    times = []
    for k in range(a.repeats):
        t0 = time.perf_counter()
        tp.cost("position", (1.0 + 0.1 * k, 0.5, C_MIN))
        times.append(time.perf_counter() - t0)
    t_eval = statistics.median(times)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        run_tasks(out, TasksOptions(check=not a.no_check))
        t_job = time.perf_counter() - t0
    print(f"one cost evaluation (Pade pilot, {tp.system((1.0, 0.5, C_MIN)).nstates} states): "
          f"{t_eval:8.3f} s (median of {a.repeats})")
    print(f"tasks job (defaults{', no HB check' if a.no_check else ''}):        {t_job:8.1f} s")
    print(f"ratio job / evaluation:                  {t_job / t_eval:8.0f}")
    print(f"within {BUDGET_S:g} s: {'yes' if t_job <= BUDGET_S else 'no'}")


def _gradients(tp):
    """The three searches at c = C_MIN, each gradient method, timed; the optima compared."""
    tp.node(C_MIN)   # the posture solution, shared by both
    found, total = {}, {}
    for mode in ("differences", "exact"):
        total[mode] = 0.0
        for task in TASKS:
            t0 = time.perf_counter()
            res = optimize_task(tp, task, TaskOptions(c_grid=(C_MIN,), gradient=mode))
            dt = time.perf_counter() - t0
            total[mode] += dt
            p = res["parameters"]
            found[mode, task] = (p["kp"], p["kv"], res["cost"])
            print(f"{mode:11s} {task:8s} {dt:7.2f} s  {res['grid'][0]['evaluations']:4d} "
                  f"evaluations  kp={p['kp']:.5f} kv={p['kv']:.5f} J={res['cost']:.9f}  "
                  f"dJ/dz={[round(res['stationarity'][k]['gradient'], 6) for k in ('kp', 'kv')]}")
    print(f"speed-up of the searches (differences / exact): "
          f"{total['differences'] / total['exact']:.2f}")
    for task in TASKS:
        d = [abs(x - y) for x, y in zip(found["exact", task], found["differences", task])]
        print(f"{task:8s} |d kp| = {d[0]:.2e}  |d kv| = {d[1]:.2e}  |d J| = {d[2]:.2e}")
    from pilotbdft.analysis.tasks.groups import GroupedTaskPilot, load_groups
    gp = GroupedTaskPilot(tp.pm, load_groups(), tp.options, tp.reference)
    gp._nodes = tp._nodes
    for label, pilot, theta in (("global (2 gains)", tp, (2.0, 0.7, C_MIN)),
                                ("per group (12 gains)", gp, (2.0,) * 6 + (0.7,) * 6 + (C_MIN,))):
        t0 = time.perf_counter()
        pilot.cost_and_gradient("position", theta)
        t_exact = time.perf_counter() - t0
        t0 = time.perf_counter()
        pilot.cost("position", theta)
        t_cost = time.perf_counter() - t0
        n = len(theta) - 1
        print(f"{label:21s} cost + exact gradient {t_exact:.3f} s; cost {t_cost:.3f} s; "
              f"forward differences ({n + 1} costs) / exact: {(n + 1) * t_cost / t_exact:.1f}")


if __name__ == "__main__":
    main()
