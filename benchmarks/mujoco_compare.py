"""MuJoCo against pilotbdft on the same exported arm: durations chosen by convergence, two ratios.

    python benchmarks/mujoco_compare.py [--repeats 5] [--tol 1e-4] [--no-process]

One process, one setting: the muscled arm + stick, a = a0 = 0.05 on every muscle (kp = kv
= 0: MuJoCo's muscles have no reflex), alpha = 1, 20 frequencies 0.8-8 Hz (log), lateral,
1 m/s^2. Both engines start from their static state (ours: the equilibrium; MuJoCo's: the
keyframe, controls held, settled unforced), which is computed once and timed apart.

* pilotbdft: `PeriodicProblem` setup + `periodic_sweep` (harmonic balance, Floquet
  multipliers included), default options. It has no duration: the periodic orbit is solved
  for directly. Its convergence is checked by re-solving with tol 1e-10 and harmonic_tol
  1e-8 (the change is printed); its error against tight time marching is docs/periodic.md's.
* MuJoCo: `io.mjcf_passive.stick_rollout` of `to_mjcf(muscles=True, a0=0.05)` (MuJoCo's muscle
  actuators at a0, the keyframe applied, its controls held; `rollout`, all frequencies in one
  batch, 2 threads). Two configurations:
  - "as exported": the file's integrator and step (implicitfast, 0.5 ms);
  - "equal accuracy": RK4 at the largest step of 2, 1, 0.5 ms (3 ms diverges) whose gains are within 0.9 `tol`
    of the reference (RK4 at 0.25 ms; its own error is printed, from the 0.5 ms difference / 15),
    so that with the duration's tenth its error is within `tol`, as ours is.
  The forcing, a control held over each step, is scaled by 1 / sinc(w dt / 2) so that its
  fundamental is exact (`stick_rollout`): what is measured is the integrator's error.
  The weld's time constant is 1 ms in all of them (the exported default at 0.5 ms), so the
  step changes the integration only, not the model.
  Durations by convergence, for each configuration: one rollout of --max-duration s, the
  gain fitted on the last whole cycles within 2 s before every end time D on a 0.5 s grid;
  the duration is the smallest D from which on every later D is within `tol` / 10 of the
  longest (all frequencies). The settle time S doubles from 1 s until the gains at (2 S, D) are
  within `tol` / 10 of those at (S, D). Both are printed.

Timed (medians of --repeats, alternating engines): our setup + sweep; MuJoCo's forced rollout
(the settle apart). Ratios = MuJoCo / pilotbdft: at MuJoCo's exported integrator with its
measured accuracy, and at equal accuracy. The gains of the two engines differ by 20-30 %
(MuJoCo's muscle law is not the chapter's; `io.mjcf_hill` is the like-for-like model), so
each engine's accuracy is against its own converged answer. With the process figure (default
on): a whole cold `pilotbdft bdft --a0 0.05 --kp 0 --alpha 1 --freqs 0.8:8:20 --no-bare`
process, the native cache as it is. The load average is printed: the machine is shared.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as benchmarks/periodic.py: small products

import argparse  # noqa: E402
import datetime  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from pilotbdft.analysis.operating import reflex_params  # noqa: E402
from pilotbdft.analysis.equilibrium import settle  # noqa: E402
from pilotbdft.analysis.steady.marching import fit_harmonic  # noqa: E402
from pilotbdft.analysis.steady.periodic import PeriodicProblem  # noqa: E402
from pilotbdft.analysis.steady.solve import periodic_sweep  # noqa: E402
from pilotbdft.io.mjcf import to_mjcf  # noqa: E402
from pilotbdft.io.mjcf_passive import stick_rollout  # noqa: E402
from pilotbdft.io.mjcf_passive import ForcedRun, cycle_fit  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402

FREQS = np.geomspace(0.8, 8.0, 20)
# RK4 steps tried for equal accuracy: 3 and 4 ms diverge with the 1 ms weld (measured 2026-12-23)
A0, WELD_TC, REF_DT, EQUAL_STEPS = 0.05, 1e-3, 2.5e-4, (2e-3, 1e-3, 5e-4)


def ours():
    """(setup + sweep callable, equilibrium seconds, the tight sweep's gains)."""
    t0 = time.perf_counter()
    pm = build_pilot_model()
    eq = pm.equations()
    pv = reflex_params(pm, eq.param_vector({"alpha": 1.0, "kp": 0.0, "kv": 0.0,
                                            "a0": np.full(len(pm.muscles), A0)}))
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    t_eq = time.perf_counter() - t0
    i = eq.state_slices[pm.stick_state].start

    def sweep(**opts):
        sol = periodic_sweep(PeriodicProblem(eq, x_eq, pv, 1.0, output_index=i), FREQS, **opts)
        return np.array([fit_harmonic(sol[f].tau, sol[f].theta, 1.0).gain for f in sorted(sol)])
    return sweep, t_eq, sweep(tol=1e-10, harmonic_tol=1e-8)


def xml_of(integrator, dt):
    return to_mjcf(muscles=True, a0=A0, integrator=integrator, timestep=dt, weld_timeconst=WELD_TC)


def gains_at(t, theta, run, end=None):
    return np.array([cycle_fit(t, th, f, run, end)[0] for f, th in zip(FREQS, theta)])


def converged_duration(xml, settle, tol, max_duration):
    """(D, [(D, max rel change vs the longest)]) from one long rollout."""
    run = ForcedRun(duration=max_duration, settle=settle)
    t, theta, _ = stick_rollout(xml, FREQS, run)
    ends = np.arange(1.0, max_duration + 1e-9, 0.5)
    g_long = gains_at(t, theta, run)
    change = [float(np.max(np.abs(gains_at(t, theta, run, e) / g_long - 1))) for e in ends]
    ok = np.array(change) <= tol
    first = next(k for k in range(ends.size) if ok[k:].all())   # the longest is always ok
    return float(ends[first]), list(zip(ends, change))


def converged_settle(xml, duration, tol):
    """(S, [(S, max rel change from S to 2 S)])."""
    settle, steps = 1.0, []
    g = _gains(xml, settle, duration)
    while settle < 64:
        g2 = _gains(xml, 2 * settle, duration)
        steps.append((settle, float(np.max(np.abs(g2 / g - 1)))))
        if steps[-1][1] <= tol:
            return settle, steps
        settle, g = 2 * settle, g2
    raise SystemExit(f"MuJoCo's settle did not converge to {tol:g} by 64 s: {steps}")


def _gains(xml, settle, duration):
    run = ForcedRun(duration=duration, settle=settle)
    t, theta, _ = stick_rollout(xml, FREQS, run)
    return gains_at(t, theta, run)


def durations(xml, tol, max_duration, label):
    """Settle and duration by convergence for one configuration; prints them."""
    d, trail = converged_duration(xml, 2.0, tol, max_duration)
    s, s_trail = converged_settle(xml, d, tol)
    if s != 2.0:                                           # the duration again at that settle
        d, trail = converged_duration(xml, s, tol, max_duration)
    shown = ", ".join(f"{e:g} s {c:.1e}" for e, c in trail if e <= d + 1.0)
    print(f"  {label}: duration {d:g} s per frequency (gain change vs {max_duration:g} s: {shown}); "
          f"settle {s:g} s (change to twice: " + ", ".join(f"{a:g} s {c:.1e}" for a, c in s_trail) + ")",
          flush=True)
    return s, d


def process_time(repeats):
    """Wall seconds (median) of a whole cold bdft process at this setting."""
    args = ["bdft", "--a0", str(A0), "--kp", "0", "--alpha", "1", "--freqs", "0.8:8:20", "--no-bare"]
    walls = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "pilotbdft", *args, "--out", d], cwd=ROOT,
                                  env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise SystemExit(f"pilotbdft {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return statistics.median(walls), " ".join(args)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tol", type=float, default=1e-4, help="relative gain tolerance (the sweep's goal)")
    ap.add_argument("--max-duration", type=float, default=12.0)
    ap.add_argument("--no-process", action="store_true", help="skip the whole-process figure")
    a = ap.parse_args(argv)
    R, tol = max(1, a.repeats), a.tol
    load0 = os.getloadavg()
    print(f"MuJoCo vs pilotbdft, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
          f"{os.cpu_count()} cores, load average {load0[0]:.2f}; {FREQS.size} frequencies "
          f"0.8-8 Hz, a0 = {A0}, kp = 0, 1 m/s^2; accuracy goal {tol:g} in gain (durations "
          f"to {tol / 10:g}, MuJoCo's step to {0.9 * tol:g})", flush=True)
    sweep, t_eq, g_tight = ours()
    g_def = sweep()
    print(f"pilotbdft: equilibrium {t_eq:.2f} s (model build included, not timed below); no duration; "
          f"default vs tight solve (tol 1e-10, harmonic_tol 1e-8): max gain change "
          f"{np.max(np.abs(g_def / g_tight - 1)):.1e}", flush=True)

    print("MuJoCo durations by convergence:", flush=True)
    xml_exp = xml_of("implicitfast", 5e-4)
    s_exp, d_exp = durations(xml_exp, tol / 10, a.max_duration, "implicitfast 0.5 ms (as exported)")
    g = {dt: _gains(xml_of("RK4", dt), s_exp, d_exp) for dt in (REF_DT, *EQUAL_STEPS)}
    g_exp = _gains(xml_exp, s_exp, d_exp)
    err = {dt: float(np.max(np.abs(g[dt] / g[REF_DT] - 1))) for dt in EQUAL_STEPS}
    err_exp = float(np.max(np.abs(g_exp / g[REF_DT] - 1)))
    print(f"  accuracy against RK4 {REF_DT * 1e3:g} ms (its own error ~{err[5e-4] / 15:.0e}): "
          f"implicitfast 0.5 ms {err_exp:.1e}; " + ", ".join(f"RK4 {dt * 1e3:g} ms {e:.1e}"
                                                              for dt, e in err.items()), flush=True)
    dt_eq = max([dt for dt, e in err.items() if e <= 0.9 * tol] or [REF_DT])
    xml_eq = xml_of("RK4", dt_eq)
    s_eq, d_eq = durations(xml_eq, tol / 10, a.max_duration, f"RK4 {dt_eq * 1e3:g} ms (equal accuracy)")
    t_settle = {}
    for key, xml, s in (("exp", xml_exp, s_exp), ("eq", xml_eq, s_eq)):
        t0 = time.perf_counter()          # the settle: the call less its (short) rollout
        forced = stick_rollout(xml, FREQS[:1], ForcedRun(duration=0.01, settle=s), threads=1)[2]
        t_settle[key] = time.perf_counter() - t0 - forced

    times = {"ours": [], "exp": [], "eq": []}
    for _ in range(R):
        t0 = time.perf_counter()
        sweep()
        times["ours"].append(time.perf_counter() - t0)
        times["exp"].append(stick_rollout(xml_exp, FREQS, ForcedRun(duration=d_exp, settle=s_exp))[2])
        times["eq"].append(stick_rollout(xml_eq, FREQS, ForcedRun(duration=d_eq, settle=s_eq))[2])
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"timed, medians of {R} (range):")
    print(f"  pilotbdft setup + sweep          {med['ours']:7.3f} s ({min(times['ours']):.3f}-{max(times['ours']):.3f})")
    print(f"  MuJoCo implicitfast 0.5 ms, {FREQS.size} x {d_exp:g} s {med['exp']:7.3f} s "
          f"({min(times['exp']):.3f}-{max(times['exp']):.3f}; settle {s_exp:g} s: {t_settle['exp']:.2f} s apart)")
    print(f"  MuJoCo RK4 {dt_eq * 1e3:g} ms, {FREQS.size} x {d_eq:g} s        {med['eq']:7.3f} s "
          f"({min(times['eq']):.3f}-{max(times['eq']):.3f}; settle {s_eq:g} s: {t_settle['eq']:.2f} s apart)")
    print(f"ratio MuJoCo / pilotbdft at MuJoCo's exported integrator (its error {err_exp:.1e}): "
          f"{med['exp'] / med['ours']:.1f}x")
    print(f"ratio MuJoCo / pilotbdft at equal accuracy (both within {tol:g}; MuJoCo {err[dt_eq] if dt_eq in err else 0:.1e}): "
          f"{med['eq'] / med['ours']:.1f}x")
    if not a.no_process:
        t_proc, cmd = process_time(max(1, R // 2))
        print(f"whole cold process `pilotbdft {cmd}`: {t_proc:.2f} s (median of {max(1, R // 2)}); "
              f"MuJoCo's rollout / process: exported {med['exp'] / t_proc:.2f}x, equal accuracy "
              f"{med['eq'] / t_proc:.2f}x")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
