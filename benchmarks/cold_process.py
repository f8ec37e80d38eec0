"""A whole cold `pilotbdft bdft` process, part by part, against MuJoCo's rollout in the same run.

    python benchmarks/cold_process.py [--repeats 3] [--no-mujoco]

The command (issue 31, part 2): ``pilotbdft bdft --a0 0.05 --kp 0 --alpha 1 --freqs
0.8:8:20 --no-bare --out DIR``, each time in a fresh process and a fresh output folder
(nothing stored), the native cache as the machine has it (run the command once before if
it is empty: an empty-cache first run is `benchmarks/main_job.py --empty-cache`'s figure).

Two variants, each a median over --repeats fresh processes: "kept", the machine's cache as
it is (a repeated cold run: the operating point of this setting and the import lists of the
code hash kept in it, `analysis.operating.stored_operating_point`, `_code`); and "first"
(skip it with --no-first), a fresh cache folder whose native/ links the machine's native
cache: compiled code kept, nothing else; with --baseline DIR also the package in DIR
(e.g. ``git archive COMMIT | tar -x -C DIR``), the machine's cache. Measured for each:

* **whole**: wall seconds of the plain command (``python -m pilotbdft ...``), from outside,
  and its CPU seconds (user + system; under load the wall time grows, the CPU time less);
* **interpreter**: wall seconds of ``python -c pass`` (interpreter and site);
* **parts**: the same command run by this script's ``--child`` driver in a fresh process,
  which first imports what the command imports at start (timed: **imports**) and then wraps
  the functions the job calls with timers. Each part is *exclusive* (the time of a timed
  part called inside another counts only for the inner one):
  model build (`build_pilot_model` and the first `equations()`), native cache
  (`analysis.native.native` / `native_library`: finding, loading and, if missing,
  compiling a library), source hash (`_code.source_hash`: the cache keys' code version),
  store (`jobs._base.open_store` and the store's get/put), equilibrium
  (`SweepRunner.equilibrium`: operating point and pose), sweep (`SweepRunner.run`),
  exports (`jobs.bdft.export_all` less its plots), plots (`jobs.bdft._plot`, with
  matplotlib's import), and the rest (argument parsing, provenance, progress, lazy imports
  outside the parts) as the child's in-process total less the parts, and start and exit
  (the interpreter, this driver's own import, the exit handlers and the end) as the
  child's wall time less its in-process total. The child runs the command as the command
  line does (``cli.main()`` on its ``sys.argv``), so it ends as the command ends
  (`cli._end_now`), its report written just before.

Overhead (the issue's "imports, model build, loading the cache, the store"; goal <= 1 s) is
the child's wall time, interpreter included, less the work: equilibrium, sweep, exports and
plots. MuJoCo's rollout (goal: the whole process faster than it) is that of
`benchmarks/mujoco_compare.py`'s functions on the same exported arm, in this process,
alternating with the processes: `stick_rollout` of `to_mjcf(muscles=True, a0=0.05)`, 20
frequencies in one batch, forced --duration s after --settle s (defaults 4 s and 1 s: the
durations `mujoco_compare.py` found by convergence to 1e-5 in gain, benchmarks/README.md,
2026-12-23), timed without the settle, as exported (implicitfast, 0.5 ms) and at equal
accuracy (RK4, 2 ms). The date (UTC) and the load average are printed: the machine is shared.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _proc import run_timed  # noqa: E402  (a sibling of this script)
ARGS = ["bdft", "--a0", "0.05", "--kp", "0", "--alpha", "1", "--freqs", "0.8:8:20", "--no-bare"]
PARTS = ("imports", "model build", "native cache", "source hash", "store", "equilibrium",
         "sweep", "exports", "plots", "rest", "start and exit")
WORK = ("equilibrium", "sweep", "exports", "plots")


# ----------------------------------------------------------------------------- the child


class _Timers:
    """Exclusive timers: a part's time less that of the timed parts called inside it."""

    def __init__(self):
        self.total, self.stack = {}, []

    def wrap(self, part, fn):
        def timed(*args, **kwargs):
            self.stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent = time.perf_counter() - t0
                inner = self.stack.pop()
                self.total[part] = self.total.get(part, 0.0) + spent - inner
                if self.stack:
                    self.stack[-1] += spent
        return timed


def _child(out, report):
    """Run the command in this (fresh) process with timers; write the parts as JSON."""
    t_start = time.perf_counter()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as the CLI sets before numpy loads
    import pilotbdft.cli
    import pilotbdft.cli.bdft  # noqa: F401
    import pilotbdft.io.netcdf  # noqa: F401
    import pilotbdft.jobs.bdft as job
    t_imports = time.perf_counter() - t_start
    from pilotbdft import _code
    from pilotbdft.analysis import native
    from pilotbdft.analysis.steady.sweep import SweepRunner
    from pilotbdft.io.store import Store
    from pilotbdft.jobs import _base
    from pilotbdft.pilot import assembly
    timers = _Timers()
    w = timers.wrap
    assembly.build_pilot_model = w("model build", assembly.build_pilot_model)
    assembly.PilotModel.equations = w("model build", assembly.PilotModel.equations)
    native.native = w("native cache", native.native)
    native.native_library = w("native cache", native.native_library)
    for module in (job, _base, _code):
        module.source_hash = w("source hash", module.source_hash)
    job.open_store = w("store", job.open_store)
    Store.get, Store.put = w("store", Store.get), w("store", Store.put)
    SweepRunner.equilibrium = w("equilibrium", SweepRunner.equilibrium)
    SweepRunner.run = w("sweep", SweepRunner.run)
    job.export_all = w("exports", job.export_all)
    job._plot = w("plots", job._plot)
    t0 = time.perf_counter()

    def write_report(code):
        parts = dict(timers.total, imports=t_imports)
        parts["rest"] = time.perf_counter() - t0 - sum(timers.total.values())
        parts["in process"] = time.perf_counter() - t_start
        Path(report).write_text(json.dumps({"code": code, "parts": parts}))
    end_now = getattr(pilotbdft.cli, "_end_now", None)   # none in a --baseline before it
    if end_now is None:
        write_report(pilotbdft.cli.main([*ARGS, "--out", str(out)]))
        return

    def report_then_end(code):   # as the command ends: after the exit handlers, no teardown
        write_report(code)
        end_now(code)
    pilotbdft.cli._end_now = report_then_end
    sys.argv = ["pilotbdft", *ARGS, "--out", str(out)]
    write_report(pilotbdft.cli.main())   # reached only when the command did not end itself


# ----------------------------------------------------------------------------- the parent


def _run(cmd, env, cpu=None):
    """Wall seconds of `cmd` in a fresh process with `env` added (fails loudly); its CPU
    seconds (user + system, the process and its children) appended to the list `cpu`."""
    root = env.get("PYTHONPATH", str(ROOT))
    return run_timed(cmd, root, {**os.environ, "PYTHONPATH": root, **env}, cpu)


def _whole(env, cpu):
    with tempfile.TemporaryDirectory() as d:
        return _run([sys.executable, "-m", "pilotbdft", *ARGS, "--out", d], env, cpu)


def _parts(env):
    """(child wall seconds, {part: seconds}) of one instrumented process."""
    with tempfile.TemporaryDirectory() as d:
        report = Path(d) / "parts.json"
        wall = _run([sys.executable, __file__, "--child", str(Path(d) / "out"), str(report)], env)
        got = json.loads(report.read_text())
    if got["code"] != 0:
        raise SystemExit(f"the instrumented command exited with {got['code']}")
    parts = got["parts"]
    parts["start and exit"] = wall - parts.pop("in process")   # interpreter, driver, shutdown
    return wall, parts


@contextlib.contextmanager
def _cache(variant, baseline=None):
    """The environment of a process: the machine's cache as it is ("kept"), or ("first")
    a fresh cache folder whose native/ is the machine's native cache (compiled code kept;
    no kept operating point, no import lists of the code hash: a first run of this
    setting); "baseline": the package in the folder `baseline`, with the machine's cache."""
    if variant != "first":
        yield {"PYTHONPATH": str(baseline)} if variant == "baseline" else {}
        return
    from pilotbdft.analysis.native import cache_dir
    native = cache_dir()
    native.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        os.symlink(native, Path(d) / "native")
        yield {"PILOTBDFT_CACHE_DIR": d}


def _mujoco(duration, settle):
    """{label: callable returning the forced rollout's seconds} (benchmarks/mujoco_compare.py)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT))
    from mujoco_compare import FREQS, xml_of
    from pilotbdft.io.mjcf_passive import stick_rollout
    from pilotbdft.io.mjcf_passive import ForcedRun
    run = ForcedRun(duration=duration, settle=settle)
    xmls = {"implicitfast 0.5 ms (as exported)": xml_of("implicitfast", 5e-4),
            "RK4 2 ms (equal accuracy)": xml_of("RK4", 2e-3)}
    return {label: (lambda xml=xml: stick_rollout(xml, FREQS, run)[2]) for label, xml in xmls.items()}


def _med(values):
    return statistics.median(values), min(values), max(values)


def _fmt(m):
    return f"{m[0]:6.3f} ({m[1]:.3f}-{m[2]:.3f})"


def _measure(repeats, variants, mujoco, baseline=None):
    """{variant: {figure: [seconds]}}, the variants and MuJoCo alternating."""
    got = {v: {k: [] for k in ("whole", "cpu", "interpreter", "child", "overhead", *PARTS)}
           for v in variants}
    got["mujoco"] = {k: [] for k in mujoco}
    for v in variants:   # untimed: a native library this code lacks compiles here, not below
        with _cache(v, baseline) as env:
            _whole(env, None)
    for _ in range(repeats):
        for v in variants:
            t = got[v]
            with _cache(v, baseline) as env:
                t["whole"].append(_whole(env, t["cpu"]))
            t["interpreter"].append(_run([sys.executable, "-c", "pass"], {}))
            with _cache(v, baseline) as env:
                wall, parts = _parts(env)
            t["child"].append(wall)
            for k in PARTS:
                t[k].append(parts.get(k, 0.0))
            t["overhead"].append(wall - sum(parts.get(k, 0.0) for k in WORK))
        for label, fn in mujoco.items():
            got["mujoco"][label].append(fn())
    return got


TITLES = {"kept": "the machine's cache as it is (a repeated cold run of this setting)",
          "first": "a first run of this setting (native code kept; no operating point, no "
                   "import lists kept)",
          "baseline": "the package of --baseline (e.g. an earlier commit, `git archive`d)"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=4.0, help="MuJoCo's forced seconds per frequency")
    ap.add_argument("--settle", type=float, default=1.0, help="MuJoCo's unforced seconds first (not timed)")
    ap.add_argument("--no-mujoco", action="store_true", help="skip MuJoCo's rollout")
    ap.add_argument("--no-first", action="store_true", help="skip the first-run variant")
    ap.add_argument("--baseline", type=Path, help="also time the package in this folder "
                    "(a checkout of an earlier commit), alternating")
    ap.add_argument("--child", nargs=2, metavar=("OUT", "REPORT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        return _child(*a.child)
    R = max(1, a.repeats)
    load0 = os.getloadavg()
    print(f"cold process, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
          f"{os.cpu_count()} cores, load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; "
          f"`pilotbdft {' '.join(ARGS)} --out DIR`, medians of {R} fresh processes", flush=True)
    mujoco = {} if a.no_mujoco else _mujoco(a.duration, a.settle)
    for fn in mujoco.values():   # untimed: MuJoCo's first rollout loads the model's plugin
        fn()
    variants = ("kept",) if a.no_first else ("kept", "first")
    variants += ("baseline",) if a.baseline else ()
    got = _measure(R, variants, mujoco, a.baseline)
    mj = {label: _med(v) for label, v in got["mujoco"].items()}
    for v in variants:
        m = {k: _med(x) for k, x in got[v].items()}
        print(f"{v}: {TITLES[v]}; parts of the instrumented process (exclusive; seconds, "
              f"median (min-max)):")
        print(f"  {'interpreter (python -c pass)':32s} {_fmt(m['interpreter'])}")
        for k in PARTS:
            print(f"  {k:32s} {_fmt(m[k])}")
        print(f"  {'instrumented process, wall':32s} {_fmt(m['child'])}")
        print(f"  overhead (wall less equilibrium, sweep, exports, plots): {_fmt(m['overhead'])}; "
              f"goal <= 1 s: {'PASS' if m['overhead'][0] <= 1.0 else 'FAIL'}")
        print(f"  whole process `python -m pilotbdft ...`: {_fmt(m['whole'])}; CPU (user + "
              f"system) {m['cpu'][0]:.3f} s")
        for label, t in mj.items():
            ratio = m["whole"][0] / t[0]
            print(f"  whole process / MuJoCo {label}: {ratio:.2f}; goal < 1: "
                  f"{'PASS' if ratio < 1 else 'FAIL'}")
    for label, t in mj.items():
        print(f"MuJoCo {label}, 20 x {a.duration:g} s (settle {a.settle:g} s apart): {_fmt(t)}")
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
