"""Periodic steady state vs time marching vs MuJoCo, in one process (medians of --repeats).

One setting (kp = 0.5, kv = 0, alpha = 1, a0 = 0.05 for every muscle: fixed, no optimiser),
20 frequencies 0.8-8 Hz (log), lateral excitation. Timed, each from the static equilibrium
(computed once, not timed):

* periodic: `PeriodicProblem` setup (linearisation, modal split, second-order pinning
  tables: once per setting) + `periodic_sweep` (harmonic balance with Floquet multipliers;
  the coupled step, and for comparison without it, `coupled=False`),
  on the equations without their linear invariants (`bondgraph.reduction`, found once per
  model and timed separately) and, for comparison, on the full equations;
  the conserved quantities pinned exactly on the equilibrium's leaf (`pin="auto"`, the
  default; `bondgraph.invariant_leaf`), at 1 and 5 m/s^2;
* for comparison, the drift pin (`pin="drift"`: second order, no march) and the previous
  default (drift pin after a march until the slowest mode of A has decayed by PIN_DECAY);
* marching: the sweep's own time marching (`steady_states`, SweepRunner defaults: CVODES
  rtol 1e-6, steady to 1e-3), integrator compiled before timing;
* mujoco: `rollout` of the exported passive arm + stick (three hinges per spherical
  joint, plain MJCF), 20 x 10 s at 1 ms (implicitfast), all frequencies in one batch on 2
  threads: the speed baseline;
* linear: `modal.transfer` (direct solves) at 1000 frequencies (and, separately,
  linearisation + modal split).

Accuracy: gains and phases of the periodic solver against a tight time-marching reference
(CVODES rtol 1e-9, steady to 1e-7) at 1 and 5 m/s^2; on the passive model (no muscles),
our periodic solver against MuJoCo: the like-for-like anchor (ball joints with our joint
law as passive forces, RK4 at 0.25 and 0.5 ms, `passive_anchor`), and the plain export.
At the main job's settings with their activations from eq. (59) (optimised, not timed),
harmonic balance and default marching against tight marching at three frequencies, 1 and
5 m/s^2 (`main_job_accuracy`; there the activations reach their clip and the response is
not smooth). State and stiffness economy: the same solver on the model with the pivot closed exactly
(`soft_pivot=False`), and where the time of one iteration goes. Prints a table of every figure against its goal.

    python benchmarks/periodic.py [--repeats 3] [--quick]
    python benchmarks/periodic.py --main-path   # the same on the main job's 20 frequencies
"""
from __future__ import annotations

import os

# small dense products (79 x 79) are 30x slower with OpenBLAS threads on a loaded 2-core
# machine; one thread per process is what a library user of small models should run
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pilotbdft.analysis.equilibrium import settle  # noqa: E402
from pilotbdft.analysis.steady.marching import SteadyStateProblem, fit_harmonic, steady_states  # noqa: E402
from pilotbdft.analysis.steady.sweep import SweepOptions  # noqa: E402
from pilotbdft.analysis.compiled import cycle_integrator  # noqa: E402
from pilotbdft.analysis.linear.modal import linear_model, transfer  # noqa: E402
from pilotbdft.analysis.operating import reflex_params  # noqa: E402
from pilotbdft.analysis.steady.periodic import PeriodicProblem  # noqa: E402
from pilotbdft.analysis.steady.solve import periodic_sweep  # noqa: E402
from pilotbdft.bondgraph.reduction import reduce_states  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402

FREQS = np.geomspace(0.8, 8.0, 20)
A0, KP = 0.05, 0.5
PIN_DECAY = 1e-2    # the previous default: drift pin after a march over which the slowest
                    # mode (3.4/s on the pilot) decays by this


def timed(fn, repeats):
    """(median seconds, last result) of `repeats` calls."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def timed_pair(fa, fb, repeats):
    """Alternating calls of fa and fb (the load drifts less between neighbours): medians
    of (wall a, wall b, cpu a, cpu b) seconds and the last results."""
    t = {k: [] for k in ("wa", "wb", "ca", "cb")}
    out = [None, None]
    for _ in range(repeats):
        for j, fn in enumerate((fa, fb)):
            w0, c0 = time.perf_counter(), time.process_time()
            out[j] = fn()
            t[("wa", "wb")[j]].append(time.perf_counter() - w0)
            t[("ca", "cb")[j]].append(time.process_time() - c0)
    return tuple(statistics.median(t[k]) for k in ("wa", "wb", "ca", "cb")), out


def setting(soft_pivot=True, muscles=True):
    pm = build_pilot_model(soft_pivot=soft_pivot, muscles=muscles)
    eq = pm.equations()
    values = {"alpha": 1.0}
    if muscles:
        values.update(kp=KP, kv=0.0, a0=np.full(len(pm.muscles), A0))
    pv = reflex_params(pm, eq.param_vector(values))      # l_op as the model's reading requires
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    return pm, eq, pv, x_eq, eq.state_slices[pm.stick_state].start


def periodic_run(eq, x_eq, pv, i, amp, reduce=True, pin="auto", coupled=True, **opts):
    prob = PeriodicProblem(eq, x_eq, pv, amp, output_index=i, reduce=reduce, pin=pin,
                           coupled=coupled)
    return prob, periodic_sweep(prob, FREQS, **opts)


def errors(sol, ref, amp):
    """(max relative gain error, max phase error deg, all converged) against ref."""
    (g, p), (gr, pr) = gains(sol, amp), gains(ref, amp)
    return np.max(np.abs(g / gr - 1)), np.max(np.abs(p - pr)), all(s.converged for s in sol.values())


def gains(results, amp):
    hs = [fit_harmonic(r.tau, r.theta, amp) for r in (results[f] for f in sorted(results))]
    return np.array([h.gain for h in hs]), np.array([h.phase_deg for h in hs])


def marching(eq, x_eq, pv, i, amp, rtol, tol, ci=None):
    ci = ci or cycle_integrator(eq, rtol=rtol, atol=rtol * 1e-2)
    return steady_states(SteadyStateProblem(ci, x_eq, pv, amp, i), FREQS,
                         SweepOptions(tol=tol, max_cycles=800, batch=len(FREQS)))


def jacobian_invariant_count(eq, p, x_ref, points=3, seed=7):
    """Constant w with w^T [df/dx, df/du] = 0 at random points: the linear invariants seen
    through the Jacobians alone (independent of the reduction's rate samples)."""
    import scipy.linalg as sla
    from pilotbdft.analysis.linear.modal import jacobian_function
    rng = np.random.default_rng(seed)
    scale = np.maximum(np.abs(x_ref), 0.1 * np.abs(x_ref).max())
    blocks = []
    for _ in range(points):
        x = x_ref + 0.05 * scale * rng.standard_normal(x_ref.size)
        blocks += [np.array(m) for m in jacobian_function(eq)(rng.random(), x,
                                                                rng.standard_normal(eq.u.numel()), p)]
    M = np.hstack(blocks)
    sv = sla.svdvals(M / np.maximum(np.linalg.norm(M, axis=1), 1e-300)[:, None])
    return int(np.sum(sv < 1e-10 * sv[0]))


def passive_anchor(params, steps=(2.5e-4, 5e-4)):
    """Like-for-like anchor on the passive model (no muscles): MuJoCo with ball joints and
    our joint law as passive forces (`io.mjcf_passive`) against our harmonic balance on
    the same model with the pivot closed exactly (MuJoCo's hinge is exact) and the
    conserved quantities pinned from a tight march (pin_decay 1e-4, rtol 1e-8: within 2e-8
    of CVODES rtol 1e-10 marching here), solved to a residual of 1e-10 (the default 1e-6
    would leave ~1e-6 in the gain, the size of what is measured). Per step: (max relative gain difference, max
    phase difference deg, MuJoCo seconds, step)."""
    from tqdm import tqdm

    from pilotbdft.io.mjcf_passive import anchor_mjcf, ball_forced_response
    _, eqp, pvp, xp, ip = setting(soft_pivot=False, muscles=False)
    _, ref = periodic_run(eqp, xp, pvp, ip, 1.0, pin_decay=1e-4, pin_rtol=1e-8, tol=1e-10)
    g_ref, p_ref = gains(ref, 1.0)
    out = []
    for dt in steps:
        with tqdm(total=FREQS.size, desc=f"MuJoCo anchor, RK4 {1e3 * dt:g} ms", file=sys.stderr,
                  leave=False) as bar:
            g, p, el = ball_forced_response(anchor_mjcf(params, timestep=dt), FREQS, 1.0,
                                            progress=lambda f: bar.update())
        out.append((np.max(np.abs(g / g_ref - 1)), np.max(np.abs(p - p_ref)), el, dt))
    return out


MAIN_FREQS = (0.8, 1.15, 2.38)   # low, mid, resonant: where docs/periodic.md measured it
MAIN_JOB_FREQS = tuple(np.geomspace(0.8, 8.0, 20))   # the main job's own (--freqs 0.8:8:20)


def main_job_accuracy(amps=(1.0, 5.0), freqs=MAIN_FREQS):
    """At the main job's settings and their activations from eq. (59) (optimised here):
    [(kp, alpha, amp, (gain, phase) errors of harmonic balance, (gain, phase) errors of
    default marching, frequencies evaluated)] against tight marching, the sweep's own
    defaults otherwise; only where the reference reached its steady state (NaN if
    nowhere: not evaluated)."""
    from pilotbdft.analysis.activations.optimize import optimize_activations
    from pilotbdft.analysis.steady.sweep import Setting, SweepOptions, SweepRunner
    from pilotbdft.jobs.bdft import PILOT_SETTINGS
    pm = build_pilot_model()
    out = []
    for kp, alpha in ((s.kp, s.alpha) for s in PILOT_SETTINGS):
        a0 = optimize_activations(pm, "gradient", kp=kp, alpha=alpha).a0
        for amp in amps:
            s = Setting(kp, 0.0, alpha, amp)
            ref = SweepRunner(pm, SweepOptions(solver="marching", rtol=1e-9, atol=1e-11, tol=1e-7,
                              max_cycles=800)).run(s, freqs, a0)
            ok = ref["converged"].values
            errs = []
            for solver in ("periodic", "marching"):
                d = SweepRunner(pm, SweepOptions(solver=solver)).run(s, freqs, a0)
                g = np.abs(d["gain"].values / ref["gain"].values - 1)[ok]
                p = np.abs(d["phase"].values - ref["phase"].values)[ok]
                errs.append((float(np.max(g)), float(np.max(p))) if ok.any() else (np.nan, np.nan))
            out.append((kp, alpha, amp, *errs, ref["frequency"].values[ok]))
    return out


def row(name, value, goal, ok, note=""):
    verdict = "n/a" if ok is None else ("PASS" if ok else "FAIL")
    print(f"| {name:<52} | {value:>16} | {goal:>14} | {verdict:>4} | {note}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="skip the 5 m/s^2 reference and MuJoCo")
    ap.add_argument("--main-path", action="store_true",
                    help="only the accuracy at the main job's activations on its own 20 "
                    "frequencies, 1 m/s^2 (about 25 min: the tight reference)")
    args = ap.parse_args(argv)
    if args.main_path:
        print_main_accuracy(main_job_accuracy((1.0,), MAIN_JOB_FREQS), MAIN_JOB_FREQS)
        return
    R = max(1, args.repeats)
    pm, eq, pv, x_eq, i = setting()
    print(f"model: {eq.nx} states; one setting kp={KP}, a0={A0}; {FREQS.size} frequencies "
          f"{FREQS[0]}-{FREQS[-1]} Hz; medians of {R}", flush=True)

    t_reduce, red = timed(lambda: reduce_states(eq, pv, x_eq), R)   # once per model
    n_jac = jacobian_invariant_count(eq, pv, x_eq)
    (t_hb, t_full, c_hb, c_full), ((prob, hb), (prob_full, hb_full)) = timed_pair(
        lambda: periodic_run(eq, x_eq, pv, i, 1.0),
        lambda: periodic_run(eq, x_eq, pv, i, 1.0, reduce=False), max(R, 5))
    t_setup, _ = timed(lambda: PeriodicProblem(eq, x_eq, pv, 1.0, output_index=i), R)
    t_nofl, _ = timed(lambda: periodic_run(eq, x_eq, pv, i, 1.0, floquet_points=0), R)
    ci = cycle_integrator(eq)
    t_tm, tm = timed(lambda: marching(eq, x_eq, pv, i, 1.0, 1e-6, 1e-3, ci), R)
    print(f"periodic {t_hb:.3f} s (full equations {t_full:.3f} s, setup {t_setup:.3f} s, without "
          f"Floquet {t_nofl:.3f} s); marching {t_tm:.2f} s", flush=True)

    acc, pinned, march_err, drift, t_amp, uncoupled = {}, {}, {}, {}, {}, {}
    for amp in ([1.0] if args.quick else [1.0, 5.0]):
        ref = marching(eq, x_eq, pv, i, amp, 1e-9, 1e-7)
        _, sol = periodic_run(eq, x_eq, pv, i, amp)
        _, sol_full = periodic_run(eq, x_eq, pv, i, amp, reduce=False)
        acc[amp] = errors(sol, ref, amp) + (sol, errors(sol_full, ref, amp))
        t_p, (_, sol_p) = timed(lambda: periodic_run(eq, x_eq, pv, i, amp, pin="drift",
                                                     pin_decay=PIN_DECAY), 1)
        _, sol_d = periodic_run(eq, x_eq, pv, i, amp, pin="drift")
        pinned[amp] = errors(sol_p, ref, amp) + (t_p,)
        drift[amp] = errors(sol_d, ref, amp)
        times, runs = timed_pair(lambda: periodic_run(eq, x_eq, pv, i, amp),
                                 lambda: periodic_run(eq, x_eq, pv, i, amp, coupled=False), max(R, 5))
        uncoupled[amp] = times + tuple(sum(s.iterations for s in r[1].values()) for r in runs)
        # the sweep's time at this amplitude: the median of those alternating runs (one run
        # right after the tight reference read 0.39 s against a median of 0.21 s)
        t_a = t_amp[amp] = t_hb if amp == 1.0 else times[0]
        t_m, tm_a = (t_tm, tm) if amp == 1.0 else timed(
            lambda: marching(eq, x_eq, pv, i, amp, 1e-6, 1e-3, ci), 1)
        march_err[amp] = errors(tm_a, ref, amp) + (t_m,)
        print(f"accuracy at {amp} m/s^2: gain {acc[amp][0]:.2e}, phase {acc[amp][1]:.2e} deg; "
              f"in {t_a:.2f} s; drift pin {drift[amp][0]:.2e}, {drift[amp][1]:.2e} deg; previous default "
              f"(drift pin after a march, decay {PIN_DECAY:g}): {pinned[amp][0]:.2e}, "
              f"{pinned[amp][1]:.2e} deg in {t_p:.2f} s", flush=True)

    split, b, c = linear_model(eq, x_eq, pv)
    f1000 = np.geomspace(0.1, 20, 1000)
    t_lin, _ = timed(lambda: transfer(split.A, b, c, f1000), max(R, 5))
    t_lin_setup, _ = timed(lambda: linear_model(eq, x_eq, pv), R)

    # state and stiffness economy: the exact pivot; and where one iteration's time goes
    pe, eqe, pve, xe, ie = setting(soft_pivot=False)
    t_hb_exact, (prob_e, hb_e) = timed(lambda: periodic_run(eqe, xe, pve, ie, 1.0), R)
    split_e, be, ce = linear_model(eqe, xe, pve)
    t_lin_e, _ = timed(lambda: transfer(split_e.A, be, ce, f1000), max(R, 5))
    N = 16
    X = prob._initial(2 * np.pi * 2.0, N)
    t_rhs, _ = timed(lambda: prob.rates(X, np.arange(N) / N / 2.0, 2 * np.pi * 2.0), 20)
    R_, F0, Xk, H, _ = prob._residual(X, 2 * np.pi * 2.0, N)
    tgt = prob.W.T @ prob.x_eq[prob.idx]
    t_lin_alg, _ = timed(lambda: prob._update(R_, F0, X, 2 * np.pi * 2.0, H, tgt), 20)

    mj = None
    if not args.quick:
        from pilotbdft.io.mjcf import to_mjcf
        from pilotbdft.io.mjcf_passive import mujoco_forced_response
        xml = to_mjcf(pm.params, timestep=1e-3, integrator="implicitfast")
        mj_times = []
        for _ in range(R):
            g_mj, p_mj, el = mujoco_forced_response(xml, FREQS, 1.0, duration=10.0)
            mj_times.append(el)
        pp, eqp, pvp, xp, ip = setting(muscles=False)
        _, hbp = periodic_run(eqp, xp, pvp, ip, 1.0)
        gp, phpp = gains(hbp, 1.0)
        mj = (statistics.median(mj_times), np.max(np.abs(g_mj / gp - 1)), np.max(np.abs(p_mj - phpp)))
        # the same size as ours: the exported arm with its 16 muscles (tendons + MuJoCo's
        # muscle actuators at a0, no reflex), the model the speed goal compares against
        xml_m = to_mjcf(pm.params, timestep=1e-3, integrator="implicitfast", muscles=True, a0=A0)
        mj_muscled = statistics.median(mujoco_forced_response(xml_m, FREQS, 1.0, duration=10.0)[2]
                                       for _ in range(R))
        anchor = passive_anchor(pm.params)
        xml_fine = to_mjcf(pm.params, timestep=5e-4, integrator="RK4", gravity=False)
        g_f, p_f, _ = mujoco_forced_response(xml_fine, FREQS[::5], 1.0, duration=10.0)
        pz = build_pilot_model(muscles=False, gravity=False)
        eqz = pz.equations()
        pvz = eqz.param_vector({})
        xz, _ = settle(eqz, pvz, eqz.state_vector(pz.initial_state(0.0)), tol=1e-10, max_rounds=8)
        iz = eqz.state_slices[pz.stick_state].start
        solz = periodic_sweep(PeriodicProblem(eqz, xz, pvz, 1.0, output_index=iz), FREQS[::5])
        gz, _ = gains(solz, 1.0)
        mj_fine = np.max(np.abs(g_f / gz - 1))
    main_acc = [] if args.quick else main_job_accuracy()

    print()
    print(f"| {'figure':<52} | {'value':>16} | {'goal':>14} | {'':>4} | note")
    print("|" + "-" * 54 + "|" + "-" * 18 + "|" + "-" * 16 + "|------|------")
    row("periodic sweep, 20 freqs, one setting (s)", f"{t_hb:.3f}", "<= 0.2", t_hb <= 0.2,
        f"setup {t_setup:.3f} s incl.; without Floquet {t_nofl:.3f} s")
    row("time marching (SweepRunner defaults) (s)", f"{t_tm:.2f}", "baseline", None)
    row("speed-up vs time marching", f"{t_tm / t_hb:.1f}x", ">= 20x", t_tm / t_hb >= 20)
    if mj:
        row("MuJoCo rollout, arm + 16 muscles, 20 x 10 s at 1 ms (s)", f"{mj_muscled:.3f}",
            "baseline", None, "exported with muscles (tendons, MuJoCo muscle actuators at a0)")
        row("speed-up vs MuJoCo (same model size)", f"{mj_muscled / t_hb:.1f}x", ">= 8x",
            mj_muscled / t_hb >= 8)
        row("MuJoCo rollout, passive export (s)", f"{mj[0]:.3f}", "-", None,
            f"no muscles: {mj[0] / t_hb:.1f}x our muscled sweep's time")
    row("periodic on the full equations (reduce=False) (s)", f"{t_full:.3f}", "-", None,
        f"reduced {t_full / t_hb:.2f}x faster (CPU {c_full:.3f} s vs {c_hb:.3f} s: "
        f"{c_full / c_hb:.2f}x); medians of {max(R, 5)} alternating runs")
    row("linear invariants eliminated (states / feed back)", f"{red.invariants.count}",
        f"= {n_jac}", red.invariants.count == n_jac,
        f"{eq.nx} -> {red.nx} states, {prob_full.n} -> {prob.n} feed back; goal: the Jacobians' "
        f"common left null space; found in {t_reduce:.3f} s once per model")
    row("zero cluster of A (conserved directions to pin)", f"{prob.n - prob.split.eigvals.size}",
        "-", None, f"full {prob_full.n - prob_full.split.eigvals.size}, "
        f"{prob.split.eigvals.size} dynamic modes either way")
    leaf = getattr(prob.pin, "leaf", None)
    row("nonlinear invariants pinned on the exact leaf", "none" if leaf is None else f"{leaf.count}",
        f"= {prob.W.shape[1]}", leaf is not None and leaf.count == prob.W.shape[1],
        "" if leaf is None else f"{leaf.states.size} kinematic states, {leaf.kept.size} kept "
        f"coordinates, RK4 {leaf.steps} steps")
    for amp, (ge, pe_, conv, sol, (gf, pf, _)) in acc.items():
        its_a = [s.iterations for s in sol.values()]
        row(f"max gain error vs tight marching at {amp:g} m/s^2", f"{ge:.2e}", "<= 1e-4", ge <= 1e-4,
            ("all converged" if conv else "NOT all converged")
            + f", iterations median {np.median(its_a):.0f}, max {max(its_a)}; full eqs {gf:.2e}")
        row(f"max phase error vs tight marching at {amp:g} m/s^2 (deg)", f"{pe_:.2e}", "<= 0.01",
            pe_ <= 0.01, f"full eqs {pf:.2e}")
        ta = t_amp[amp]
        row(f"  periodic sweep at {amp:g} m/s^2 (s)", f"{ta:.3f}", "<= 0.2", ta <= 0.2,
            f"{march_err[amp][3] / ta:.1f}x vs marching at {amp:g} m/s^2 (goal >= 20x)")
        tc, tu, cc, cu, ic, iu = uncoupled[amp]
        row(f"  without the coupled step (coupled=False) (s)", f"{tu:.3f}", "-", None,
            f"coupled {tc:.3f} s, {tu / tc:.2f}x (CPU {cu:.3f} vs {cc:.3f} s); iterations {iu} vs "
            f"{ic}; medians of {max(R, 5)} alternating runs")
        gd, pd_, convd = drift[amp]
        row(f"  drift pin (second order, no march): gain / phase (deg)", f"{gd:.1e} / {pd_:.1e}",
            "1e-4 / 0.01", gd <= 1e-4 and pd_ <= 0.01 and convd, "what the exact leaf removes")
        gp, pp_, convp, tp = pinned[amp]
        row(f"  previous default (drift pin, march {PIN_DECAY:g}): gain / phase", f"{gp:.1e} / {pp_:.1e}",
            "1e-4 / 0.01", gp <= 1e-4 and pp_ <= 0.01 and convp,
            f"{tp:.2f} s for 20 freqs: the leaf pin is {tp / ta:.1f}x faster")
        gm, pm_, _, tmv = march_err[amp]
        row(f"  default marching: gain / phase (deg)", f"{gm:.1e} / {pm_:.1e}", "1e-4 / 0.01",
            gm <= 1e-4 and pm_ <= 0.01, f"the baseline's own accuracy (rtol 1e-6, steady 1e-3), "
            f"{tmv:.2f} s")
    its = [s.iterations for s in hb.values()]
    mults = max(float(np.max(np.abs(s.floquet))) for s in hb.values())
    row("iterations per frequency (median, max)", f"{np.median(its):.0f}, {max(its)}", "-", None)
    row("harmonics solved / significant (max)", f"{max(s.harmonics for s in hb.values())} / "
        f"{max(s.harmonics_significant for s in hb.values())}", "-", None)
    row("largest Floquet multiplier modulus", f"{mults:.3f}", "< 1 (stable)", mults < 1)
    row("linear BDFT, 1000 freqs, from the split (ms)", f"{1e3 * t_lin:.2f}", "<= 10", t_lin <= 0.01,
        f"linearise + split {t_lin_setup:.3f} s once")
    row("exact pivot: periodic sweep (s)", f"{t_hb_exact:.3f}", "-", None,
        f"{eqe.nx} states, {prob_e.n} feed back, {prob_e.split.eigvals.size} modes, "
        f"|lambda|max {np.max(np.abs(prob_e.split.eigvals)):.0f}/s vs "
        f"{np.max(np.abs(prob.split.eigvals)):.0f}/s soft")
    row("exact pivot: linear 1000 freqs (ms)", f"{1e3 * t_lin_e:.2f}", "-", None)
    row("one iteration: RHS at 16 points / linear algebra (ms)",
        f"{1e3 * t_rhs:.2f} / {1e3 * t_lin_alg:.2f}", "-", None,
        f"{eq.nx} states, {prob.n} feed back, {prob.split.eigvals.size} dynamic modes")
    if mj:
        (g_hi, p_hi, t_hi, dt_hi), (g_lo, p_lo, t_lo, dt_lo) = anchor
        row("passive model: gain diff MuJoCo vs ours", f"{g_hi:.2e}", "~1e-6", g_hi <= 1e-6,
            f"phase {p_hi:.1e} deg; ball joints + our joint law as passive forces, RK4 "
            f"{1e3 * dt_hi:g} ms, {t_hi:.0f} s; ours: exact pivot, HB pinned from a tight march")
        row(f"  same at {1e3 * dt_lo:g} ms (convergence in the step)", f"{g_lo:.2e}", "-", None,
            f"phase {p_lo:.1e} deg; {t_lo:.0f} s; the grip weld's compliance ~ dt^2 (tc = dt)")
        row("plain export (3 hinges, implicitfast 1 ms) vs ours", f"{mj[1]:.2e}", "-", None,
            f"phase {mj[2]:.3f} deg; soft pivot; Euler-angle hinge springs vs quaternion springs "
            f"at the sag; the passive speed row uses this model")
        row("plain export, no gravity: RK4 0.5 ms vs ours", f"{mj_fine:.2e}", "-", None,
            "4 frequencies at 1 m/s^2; 3 hinges: Euler-angle springs differ from ours at 2nd "
            "order in the response (1.7e-5 at 0.01 m/s^2)")
    print_main_accuracy(main_acc, MAIN_FREQS, header=False)


def print_main_accuracy(results, freqs, header=True):
    """The rows of `main_job_accuracy`: a verdict where the reference reached its steady
    state, "not evaluated" where it did not anywhere."""
    if header:
        print(f"| {'figure':<52} | {'value':>16} | {'goal':>14} | {'':>4} | note")
    for kp, alpha, amp, (ge, pe_), (gm, pm_), used in results:
        ok = None if np.isnan(ge) else bool(ge <= 1e-4 and pe_ <= 0.01)
        where = (f"{', '.join(f'{f:g}' for f in freqs)} Hz" if len(freqs) <= 5 else
                 f"{len(freqs)} frequencies {min(freqs):g}-{max(freqs):g} Hz")
        if len(used) < len(freqs):
            where += f" ({len(freqs) - len(used)} not evaluated: the reference not steady)"
        row(f"main job's a0, kp={kp:g} alpha={alpha:g}, {amp:g} m/s^2: gain / phase",
            "not evaluated" if ok is None else f"{ge:.1e} / {pe_:.1e}", "1e-4 / 0.01", ok,
            f"vs tight marching at {where}, a0 from eq. (59) (activations reach their clip); "
            f"default marching {gm:.1e} / {pm_:.1e}")


if __name__ == "__main__":
    main()
