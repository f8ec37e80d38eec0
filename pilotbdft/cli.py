"""pilotbdft command line. Thin: parse, call the library, write files, report.

Every user error ends as one clear line on stderr and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_SETTINGS = [(0.5, 1.0), (1.25, 5.0)]   # the chapter's (kp, alpha) pairs of Fig. 3-17


class UserError(Exception):
    pass


def _floats(text, name):
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--{name}: expected a number or a comma list, got '{text}'") from None
    if not vals or not all(np.isfinite(vals)):
        raise UserError(f"--{name}: expected finite numbers, got '{text}'")
    return vals


def _load(args):
    from .pilot.params import PilotDataError, load_pilot
    try:
        params = load_pilot(getattr(args, "model", None))
        if getattr(args, "with_deltoid", False):
            params = params.with_changes({"muscles": {k: {"enabled": True}
                                                      for k in ("DELT1", "DELT2", "DELT3")}})
        return params
    except (PilotDataError, FileNotFoundError, OSError) as exc:
        raise UserError(f"model file: {exc}") from None


def _freqs(args):
    from .analysis.bdft import parse_freqs
    try:
        return parse_freqs(args.freqs)
    except ValueError as exc:
        raise UserError(f"--freqs: {exc}") from None


def _progress(total, desc):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="freq", leave=True, file=sys.stderr,
                disable=not sys.stderr.isatty() and total < 2)


def _a0_for(pm, args, kp, kv, alpha, out):
    """a0 from --a0 (value or JSON/CSV file) or the optimiser, cached by setting."""
    from .analysis.optimize import cached_activations
    n = len(pm.muscles)
    if getattr(args, "a0", None):
        spec = args.a0
        path = Path(spec)
        if path.exists():
            try:
                if path.suffix == ".json":
                    data = json.loads(path.read_text())
                    vals = [float(v) for v in (data["a0"] if isinstance(data, dict) else data)]
                else:
                    vals = [float(line.split(",")[-1]) for line in path.read_text().splitlines()[1:] if line.strip()]
            except (ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
                raise UserError(f"--a0 {spec}: cannot read activations ({exc})") from None
        else:
            vals = _floats(spec, "a0")
            vals = vals * n if len(vals) == 1 else vals
        if len(vals) != n:
            raise UserError(f"--a0: need {n} activations (or one for all), got {len(vals)}")
        bad = [v for v in vals if not 0 <= v <= 1]
        if bad:
            raise UserError(f"--a0: activations must lie in [0, 1], got {bad[0]:g}")
        return np.asarray(vals, float), None
    cache = Path(args.cache) if getattr(args, "cache", None) else Path(out) / "cache"
    t0 = time.perf_counter()
    print(f"  optimising a0 for kp={kp:g}, alpha={alpha:g} (gradient method, cached in {cache}) ...",
          file=sys.stderr, flush=True)
    res = cached_activations(pm, cache, kp=kp, kv=kv, alpha=alpha,
                             method=getattr(args, "method", "gradient") or "gradient")
    print(f"  a0 ready in {time.perf_counter() - t0:.1f} s (J = {res.J:.4g})", file=sys.stderr)
    return np.asarray(res.a0, float), res


# ----------------------------------------------------------------------------- bdft


def cmd_bdft(args):
    from .analysis.plots import bode, spectrogram
    from .analysis.sweep import Setting, SweepRunner, trend_numbers
    from .pilot.assembly import build_pilot_model
    freqs = _freqs(args)
    if args.amplitude <= 0 or not np.isfinite(args.amplitude):
        raise UserError(f"--amplitude must be > 0 m/s^2, got {args.amplitude}")
    if args.kp is None and args.alpha is None:
        settings = DEFAULT_SETTINGS
    else:
        kps = _floats(args.kp if args.kp is not None else "0.5", "kp")
        alphas = _floats(args.alpha if args.alpha is not None else "1", "alpha")
        settings = [(k, a) for k in kps for a in alphas]
    if any(a <= 0 for _, a in settings):
        raise UserError("--alpha must be > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = _load(args)
    t_start = time.perf_counter()
    pm = build_pilot_model(params, reflex_input=args.reflex_input)
    runner = SweepRunner(pm, tol=args.tol)
    results, summary = [], []
    for kp, alpha in settings:
        a0, opt = _a0_for(pm, args, kp, args.kv, alpha, out)
        s = Setting(kp, args.kv, alpha, args.amplitude, True)
        with _progress(len(freqs), s.label) as bar:
            ds = runner.run(s, freqs, a0, out, bar, model_name=str(args.model or "default"))
        results.append(ds)
        summary.append({"setting": s.label, **trend_numbers(ds), "a0": a0.tolist(),
                        "J": opt.J if opt else None})
    if not args.no_bare:
        bare = SweepRunner(build_pilot_model(params, with_pilot=False), tol=args.tol)
        s = Setting(0.0, 0.0, 1.0, args.amplitude, False)
        with _progress(len(freqs), s.label) as bar:
            results.append(bare.run(s, freqs, None, out, bar))
        summary.append({"setting": s.label, **trend_numbers(results[-1])})
    bode(results, out / "bdft.png")
    spectrogram([r for r in results if int(r.attrs["pilot"])], out / "spectrogram.png")
    _write_netcdf(results, out / "bdft.nc")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    dt = time.perf_counter() - t_start
    print(f"BDFT done in {dt:.1f} s for {len(results)} setting(s) x {len(freqs)} frequencies.")
    for row in summary:
        low = row["low_freq_gain"]
        low_txt = f", mean gain below 1 Hz {low:.4f}" if np.isfinite(low) else ""
        print(f"  {row['setting']:<22} resonance {row['resonance_hz']:.2f} Hz, peak gain "
              f"{row['peak_gain']:.4f} rad/(m/s^2){low_txt}")
    bad = [f"{r.attrs['setting']}" for r in results if not r["converged"].values.all()]
    if bad:
        print(f"  warning: some frequencies did not reach steady state in {', '.join(bad)} "
              "(marked with red crosses; raise --max-cycles)", file=sys.stderr)
    print(f"Results in {out}/: bdft.csv, spectra.csv, bdft.nc, summary.json; plots bdft.png "
          "(Bode, pilot and bare stick) and spectrogram.png")
    return 0


def _write_netcdf(results, path):
    import xarray as xr
    try:
        if len(results) == 1 and "setting" not in results[0].attrs:
            combined = results[0]
        else:
            combined = xr.concat([r.expand_dims(setting=[r.attrs["setting"]]) for r in results],
                                 dim="setting", join="outer", combine_attrs="drop")
        combined.to_netcdf(path)
    except Exception as exc:  # netCDF backends are optional; CSV is the primary record
        print(f"  note: netCDF not written ({exc}); CSV files hold the same data", file=sys.stderr)


# ----------------------------------------------------------------------------- model


def cmd_model_show(args):
    from .pilot.assembly import build_pilot_model
    params = _load(args)
    pm = build_pilot_model(params)
    eq = pm.equations()
    print(f"pilot model from {params.path}")
    print("bodies:")
    for name, b in params.bodies.items():
        print(f"  {name:<8} mass {b.mass:.4f} kg, COM {np.round(b.com, 4).tolist()} m ({b.frame})")
    print("joints (spherical, 3 rotational DOF each -> 9 DOF):")
    for name, j in params.joints.items():
        tag = " [scaled by alpha]" if name in params.alpha_joints else ""
        print(f"  {name:<8} {j.parent}->{j.child} stiffness {j.stiffness.tolist()} N m/rad, "
              f"damping {j.damping.tolist()} N m s/rad{tag}")
    st = params.stick
    print(f"stick: length {st.length} m, spring {st.spring:.3f} N m/rad, damping "
          f"{st.damping:.3f} N m s/rad, pivot softened by k={st.pivot_stiffness:g} N/m, "
          f"c={st.pivot_damping:g} N s/m")
    print(f"muscles: {len(pm.muscles)} ({', '.join(pm.muscle_labels)})")
    print(f"bond graph: {len(pm.model.elements)} elements, {len(pm.model.bonds)} bonds, "
          f"{len(pm.model.signals)} signal links; {eq.nx} states; "
          f"{len(eq.causality.derivative)} inertias in derivative causality "
          f"({', '.join(e.name for e in eq.causality.derivative)}), {eq.implicit['method']}")
    if pm.soft_pivot:
        from .analysis.linear import spurious_modes
        f, z = spurious_modes(pm)
        print("singular-perturbation (pivot) modes at the reference posture: " +
              ", ".join(f"{fi:.0f} Hz (zeta {zi:.2f})" for fi, zi in zip(f, z)) +
              " (overdamped ones not listed); BDFT band ends at 8 Hz")
    print("states: " + ", ".join(eq.state_names))
    print("parameters: " + ", ".join(f"{n} [{eq.units.get(n, '')}]" for n in eq.param_names))
    print("sources: " + "; ".join(f"{k}: {v}" for k, v in list(params.sources.items())[:12]))
    return 0


def cmd_model_export(args):
    params = _load(args)
    data = params.to_dict()
    text = json.dumps(data, indent=2, default=lambda o: np.asarray(o).tolist())
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def cmd_graph(args):
    from .bondgraph import BondGraphError
    from .bondgraph.draw import render, to_dot
    from .pilot.assembly import build_pilot_model
    pm = build_pilot_model(_load(args), with_pilot=not args.bare)
    pm.equations()  # assigns causality so the strokes are drawn
    if not args.out:
        print(to_dot(pm.model))
        return 0
    try:
        paths = render(pm.model, args.out)
    except BondGraphError as exc:
        raise UserError(str(exc)) from None
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def cmd_muscles(args):
    from .pilot.assembly import build_pilot_model
    from .physiology import f3
    pm = build_pilot_model(_load(args))
    print(f"{'#':>2} {'name':<11} {'bodies':<19} {'f0 [N]':>7} {'l0 [m]':>7} {'l_ref [m]':>9} "
          f"{'l_norm':>7} {'passive [N]':>11}  moment arms at reference [m] (shoulder, elbow, wrist)")
    for mu in pm.muscles:
        spec = mu["muscle"]
        arms = _moment_arms(pm, mu)
        passive = spec.f0 * float(f3(mu["l_ref"] / mu["l_norm"]))
        print(f"{spec.number:>2} {spec.label:<11} {spec.origin_body + '-' + spec.insertion_body:<19} "
              f"{spec.f0:>7.1f} {spec.l0:>7.4f} {mu['l_ref']:>9.4f} {mu['l_norm']:>7.4f} "
              f"{passive:>11.3f}  {arms}")
    print(f"{len(pm.muscles)} muscles; normalising length: {pm.options['normalisation']} "
          "(x = l / l_norm = 1 at the reference posture)")
    return 0


def _moment_arms(pm, mu):
    """|r x u| about each joint centre the muscle line spans, at the reference posture."""
    p = pm.params
    spec = mu["muscle"]
    a = pm.bodies[spec.origin_body].position(spec.origin)
    b = pm.bodies[spec.insertion_body].position(spec.insertion)
    u = (b - a) / np.linalg.norm(b - a)
    centres = {"shoulder": p.posture.shoulder, "elbow": p.posture.elbow, "wrist": p.posture.wrist}
    order = ["airframe", "humerus", "forearm", "stick"]
    i0, i1 = order.index(spec.origin_body), order.index(spec.insertion_body)
    spanned = list(centres)[i0:i1]
    return ", ".join(f"{j} {np.linalg.norm(np.cross(centres[j] - a, u)):.4f}" for j in spanned)


def cmd_simulate(args):
    from .analysis.plots import time_histories
    from .bondgraph import BondGraphError, simulate
    from .pilot.assembly import build_pilot_model
    import casadi as ca
    if args.duration <= 0:
        raise UserError(f"--duration must be > 0 s, got {args.duration}")
    pm = build_pilot_model(_load(args), with_pilot=not args.bare, gravity=not args.no_gravity,
                           soft_pivot=not args.exact_pivot,
                           activation_dynamics=args.activation_dynamics)
    eq = pm.equations()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = {}
    if pm.muscles:
        a0, _ = _a0_for(pm, args, args.kp, args.kv, args.alpha, out) if args.a0 or args.optimize else (np.full(len(pm.muscles), 0.05), None)
        params = {"a0": a0, "kp": args.kp, "kv": args.kv}
    params["alpha"] = args.alpha
    A, f = args.accel_amplitude, args.accel_freq
    inputs = {"airframe_accel": (lambda t: ca.vertcat(0, 0, A * ca.sin(2 * ca.pi * f * t)))} if A else {}
    try:
        x0 = pm.initial_state(args.stick_angle0)
        if args.activation_dynamics:  # start the activations at a0
            for mu, a in zip(pm.muscles, params["a0"]):
                x0[f"{mu['name']}.activation_state"] = [a]
        wanted = ["*.rotation"] + (["pivot.deflection"] if pm.soft_pivot else ["pivot_exact.violation"])
        wanted += ["*.a", "*.tension"] if pm.muscles else []
        ds = simulate(eq, args.duration, n_out=int(args.duration * 200) + 1, x0=x0, params=params,
                      inputs=inputs, outputs=[w for w in wanted if any(
                          __import__("fnmatch").fnmatchcase(k, w) for k in eq.outputs)],
                      rtol=1e-7, atol=1e-9)
    except (BondGraphError, ValueError) as exc:
        raise UserError(f"simulation failed: {exc}") from None
    stick = f"state:{pm.stick_state}"
    if args.format == "csv":
        _flat_csv(ds, out / "simulation.csv")
    else:
        _write_netcdf([ds], out / "simulation.nc")
    time_histories(ds, out / "simulation.png", stick, "Stick angle, " + ("pilot" if pm.with_pilot else "bare stick"))
    th = ds[stick].values[:, 0]
    print(f"simulated {args.duration} s ({ds.attrs['wall_time_s']:.2f} s wall): stick angle "
          f"{th[0]:.4f} -> {th[-1]:.4f} rad; files in {out}/")
    return 0


def _flat_csv(ds, path):
    """One column per scalar component (name[i] for vectors), time first."""
    cols, names = [ds["time"].values], ["time_s"]
    for k, v in ds.data_vars.items():
        a = v.values.reshape(len(ds["time"]), -1)
        cols.extend(a.T)
        names.extend([k] if a.shape[1] == 1 else [f"{k}[{i}]" for i in range(a.shape[1])])
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="")


def cmd_optimize(args):
    from .analysis.optimize import optimize_activations
    from .analysis.plots import activation_bars
    from .pilot.assembly import build_pilot_model
    pm = build_pilot_model(_load(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for kp in _floats(args.kp, "kp"):
        for alpha in _floats(args.alpha, "alpha"):
            from tqdm import tqdm
            with tqdm(desc=f"kp={kp:g} alpha={alpha:g} {args.method}", unit="eval", file=sys.stderr) as bar:
                def cb(i, J):
                    bar.update(1)
                    bar.set_postfix(J=f"{J:.4g}")
                r = optimize_activations(pm, args.method, kp=kp, kv=args.kv, alpha=alpha,
                                         T=args.duration, callback=cb, criterion=args.criterion,
                                         starts=max(1, args.starts))
            results.append(r)
            tag = f"kp{kp:g}_alpha{alpha:g}_{args.method}"
            (out / f"a0_{tag}.json").write_text(r.to_json())
            with (out / f"a0_{tag}.csv").open("w") as fh:
                fh.write("number,muscle,a0\n")
                for i, (lab, v) in enumerate(zip(r.labels, r.a0)):
                    fh.write(f"{i + 1},{lab},{v:.6f}\n")
            print(f"kp={kp:g} alpha={alpha:g} {args.method}: J={r.J:.6g}, {r.iterations} iterations, "
                  f"{r.evaluations} evaluations, {r.wall_time_s:.1f} s, final posture error "
                  f"{r.posture_error_rad:.4f} rad")
            top = np.argsort(r.a0)[::-1][:3]
            print("  largest a0: " + ", ".join(f"{int(i) + 1} {r.labels[i]} {r.a0[i]:.3f}" for i in top))
    activation_bars(results, out / "activations.png")
    print(f"wrote a0 CSV/JSON and activations.png in {out}/")
    return 0


def _runner_and_a0(args, out):
    from .analysis.sweep import SweepRunner
    from .pilot.assembly import build_pilot_model
    pm = build_pilot_model(_load(args))
    runner = SweepRunner(pm, tol=getattr(args, "tol", 1e-3))

    def a0_for(kp, kv, alpha):
        return _a0_for(pm, args, kp, kv, alpha, out)[0]
    return pm, runner, a0_for


def cmd_study(args):
    from .analysis.plots import bode
    from .analysis.study import run_study
    freqs = _freqs(args)
    kps, alphas = _floats(args.kp, "kp"), _floats(args.alpha, "alpha")
    if any(a <= 0 for a in alphas):
        raise UserError("--alpha must be > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pm, runner, a0_for = _runner_and_a0(args, out)
    settings = [(k, a, args.kv, args.amplitude) for k in kps for a in alphas]
    with _progress(len(settings) * len(freqs), "study") as bar:
        combined, results, trends = run_study(runner, settings, freqs, a0_for, out, bar)
    _write_netcdf(results, out / "study.nc")
    bode(results, out / "study_bode.png", title="BDFT over (kp, alpha)")
    with (out / "trends.csv").open("w") as fh:
        fh.write("setting,kp,alpha,kv,resonance_hz,peak_gain_rad_per_mps2,low_freq_gain_rad_per_mps2\n")
        for t in trends:
            fh.write(f"\"{t['setting']}\",{t['kp']},{t['alpha']},{t['kv']},{t['resonance_hz']:.6g},"
                     f"{t['peak_gain']:.6g},{t['low_freq_gain']:.6g}\n")
    print(f"{'setting':<24} {'resonance [Hz]':>14} {'peak gain':>10} {'gain < 1 Hz':>11}")
    for t in trends:
        print(f"{t['setting']:<24} {t['resonance_hz']:>14.2f} {t['peak_gain']:>10.4f} {t['low_freq_gain']:>11.4f}")
    print(f"wrote study.nc, trends.csv, study_bode.png, bdft.csv in {out}/")
    return 0


def cmd_fit(args):
    from .analysis.plots import bode
    from .analysis.study import MeasuredDataError, comparison_table, identify, read_measured
    from .analysis.sweep import Setting
    try:
        meas = read_measured(args.measured)
    except MeasuredDataError as exc:
        raise UserError(f"--measured: {exc}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pm, runner, a0_for = _runner_and_a0(args, out)
    import pandas as pd
    rows, fitted = [], []
    for task in meas.tasks():
        m = meas.select(task)
        def cb(i, kp, alpha, err):
            print(f"  [{task}] evaluation {i}: kp={kp:.3f} alpha={alpha:.3f} misfit {err:.4f} decades",
                  file=sys.stderr)
        kp, alpha, err, n = identify(runner, m, a0_for, kp_bounds=(args.kp_min, args.kp_max),
                                     alpha_bounds=(args.alpha_min, args.alpha_max),
                                     grid=(args.grid, args.grid), progress=cb)
        ds = runner.run(Setting(kp, 0.0, alpha), np.unique(m.frequency_hz), a0_for(kp, 0.0, alpha))
        fitted.append(ds)
        for r in comparison_table(ds, m):
            rows.append({"task": task, "kp": kp, "alpha": alpha, **r})
        print(f"{task}: best kp = {kp:.3f}, alpha = {alpha:.3f}, RMS log10-gain misfit "
              f"{err:.4f} decades ({n} settings simulated)")
    pd.DataFrame(rows).to_csv(out / "fit.csv", index=False)
    bode(fitted, out / "fit.png", measured=pd.DataFrame({
        "frequency_hz": meas.frequency_hz, "gain_rad_per_mps2": meas.gain,
        "phase_deg": meas.phase_deg, "task": meas.task}), title="Model vs measured BDFT")
    print(f"wrote fit.csv (error per frequency) and fit.png in {out}/")
    return 0


def cmd_reproduce(args):
    from .analysis.report import reproduce
    from .pilot.assembly import build_pilot_model
    params = _load(args)
    path = reproduce(build_pilot_model(params), build_pilot_model(params, with_pilot=False),
                     args.out, _freqs(args),
                     log=lambda s: print(s, file=sys.stderr),
                     progress_factory=lambda n, d: _progress(n, d))
    print(Path(path).read_text())
    print(f"figures and report in {args.out}/")
    return 0


def cmd_population(args):
    from .analysis.population import Spread, envelope_plot, population_bdft
    from .analysis.sweep import Setting
    freqs = _freqs(args)
    if args.n < 1:
        raise UserError(f"--n must be >= 1, got {args.n}")
    if args.alpha <= 0:
        raise UserError("--alpha must be > 0")
    params = _load(args)
    a0 = None
    if args.a0:
        vals = _floats(args.a0, "a0")
        n = len(params.enabled_muscles)
        a0 = vals * n if len(vals) == 1 else vals
        if len(a0) != n or not all(0 <= v <= 1 for v in a0):
            raise UserError(f"--a0: need {n} activations in [0, 1]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm
    with tqdm(total=args.n, desc="pilots", unit="pilot", file=sys.stderr) as bar:
        ds = population_bdft(params, args.n, Setting(args.kp, args.kv, args.alpha), freqs, a0,
                             seed=args.seed, spread=Spread(args.mass_cv, args.stiffness_cv,
                                                           args.strength_cv),
                             workers=args.workers, on_done=lambda r: bar.update(1))
    _write_netcdf([ds], out / "population.nc")
    envelope_plot(ds, out / "envelope.png")
    g = ds["gain"].values
    rows = ["frequency_hz,gain_min,gain_median,gain_max"]
    rows += [f"{f:.6g},{lo:.6g},{md:.6g},{hi:.6g}" for f, lo, md, hi in
             zip(freqs, np.nanmin(g, 0), np.nanmedian(g, 0), np.nanmax(g, 0))]
    (out / "envelope.csv").write_text("\n".join(rows) + "\n")
    i = int(np.nanargmax(np.nanmax(g, 0)))
    print(f"{args.n} pilots: peak gain {np.nanmin(g[:, i]):.4f}-{np.nanmax(g[:, i]):.4f} "
          f"rad/(m/s^2) at {freqs[i]:.2f} Hz; files envelope.png, envelope.csv, population.nc in {out}/")
    return 0


def cmd_curves(args):
    from .analysis.plots import muscle_curves
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    muscle_curves(args.out)
    print(f"wrote {args.out}")
    return 0


# ----------------------------------------------------------------------------- parser


def build_parser():
    p = argparse.ArgumentParser(
        prog="pilotbdft",
        description="Predict the biodynamic feedthrough (BDFT) of a helicopter pilot's right arm "
                    "on the cyclic stick from a multibond-graph neuromusculoskeletal model. "
                    "Start with `pilotbdft bdft --out results`.")
    sub = p.add_subparsers(dest="command", required=True)

    def model_opt(sp):
        sp.add_argument("--model", help="pilot data file (TOML); default: the bundled pilot")
        sp.add_argument("--with-deltoid", action="store_true", help="add the 3 deltoid bundles")

    b = sub.add_parser("bdft", help="lateral BDFT of the pilot (main job)")
    model_opt(b)
    b.add_argument("--kp", help="reflex gain(s), e.g. 0.5 or 0,0.5,1.25 (default: the chapter's two settings)")
    b.add_argument("--alpha", help="shoulder/wrist stiffness-damping factor(s)")
    b.add_argument("--kv", type=float, default=0.0, help="reflex gain on lengthening speed")
    b.add_argument("--freqs", default="0.8:8:20", help="start:stop:count (log-spaced) or a comma list, Hz")
    b.add_argument("--amplitude", type=float, default=1.0, help="lateral acceleration amplitude, m/s^2")
    b.add_argument("--a0", help="activations: one value, a comma list, or a JSON/CSV file (skips optimisation)")
    b.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    b.add_argument("--tol", type=float, default=1e-3, help="steady-state tolerance (relative)")
    b.add_argument("--no-bare", action="store_true", help="skip the bare-stick sweep")
    b.add_argument("--reflex-input", default="stretch", choices=["stretch", "length"],
                   help="x in eq. (57): stretch from the reference posture (default) or l/l_norm")
    b.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    b.add_argument("--out", default="results", help="output directory")
    b.set_defaults(fn=cmd_bdft)

    m = sub.add_parser("model", help="show or export the model")
    msub = m.add_subparsers(dest="action", required=True)
    ms = msub.add_parser("show")
    model_opt(ms)
    ms.set_defaults(fn=cmd_model_show)
    me = msub.add_parser("export")
    model_opt(me)
    me.add_argument("--format", default="json", choices=["json"])
    me.add_argument("--out")
    me.set_defaults(fn=cmd_model_export)

    g = sub.add_parser("graph", help="the model's bond graph as DOT/SVG/PNG")
    model_opt(g)
    g.add_argument("--bare", action="store_true", help="the bare stick only")
    g.add_argument("--out", help="file (.dot/.svg/.png); default: DOT on stdout")
    g.set_defaults(fn=cmd_graph)

    mu = sub.add_parser("muscles", help="table of the muscles at the reference posture")
    model_opt(mu)
    mu.set_defaults(fn=cmd_muscles)

    s = sub.add_parser("simulate", help="time histories of the arm + stick")
    model_opt(s)
    s.add_argument("--duration", type=float, default=3.0)
    s.add_argument("--stick-angle0", type=float, default=0.02, help="initial stick angle, rad")
    s.add_argument("--accel-amplitude", type=float, default=0.0, help="lateral acceleration, m/s^2")
    s.add_argument("--accel-freq", type=float, default=2.0, help="Hz")
    s.add_argument("--a0", help="activations (value, list or file); default 0.05 each")
    s.add_argument("--optimize", action="store_true", help="optimise a0 first")
    s.add_argument("--kp", type=float, default=0.0)
    s.add_argument("--kv", type=float, default=0.0)
    s.add_argument("--alpha", type=float, default=1.0)
    s.add_argument("--bare", action="store_true")
    s.add_argument("--no-gravity", action="store_true")
    s.add_argument("--exact-pivot", action="store_true",
                   help="close the loop exactly (Lagrange multiplier) instead of the stiff C + R")
    s.add_argument("--activation-dynamics", action="store_true",
                   help="excitation -> activation dynamics (10 ms up, 40 ms down)")
    s.add_argument("--format", default="csv", choices=["csv", "netcdf"])
    s.add_argument("--out", default="results/simulate")
    s.set_defaults(fn=cmd_simulate)

    o = sub.add_parser("optimize", help="initial activations a0 by minimising eq. (59)")
    model_opt(o)
    o.add_argument("--kp", default="0.5")
    o.add_argument("--alpha", default="1")
    o.add_argument("--kv", type=float, default=0.0)
    o.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    o.add_argument("--duration", type=float, default=6.0, help="free-response horizon T, s")
    o.add_argument("--starts", type=int, default=1,
                   help="gradient method: number of starts (a0 = 0, 0.05, then random)")
    o.add_argument("--criterion", default="work", choices=["work", "stress"],
                   help="effort term: (sum of muscle work)^2 (eq. 59) or sum of squared muscle stress")
    o.add_argument("--out", default="results/optimize")
    o.set_defaults(fn=cmd_optimize)

    st = sub.add_parser("study", help="BDFT for every (kp, alpha): netCDF, overlaid Bode, trends")
    model_opt(st)
    st.add_argument("--kp", default="0,0.5,1.25")
    st.add_argument("--alpha", default="1,5")
    st.add_argument("--kv", type=float, default=0.0)
    st.add_argument("--amplitude", type=float, default=1.0)
    st.add_argument("--freqs", default="0.8:8:20")
    st.add_argument("--a0", help="fixed activations instead of the optimiser")
    st.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    st.add_argument("--out", default="results/study")
    st.set_defaults(fn=cmd_study)

    ft = sub.add_parser("fit", help="compare with measured BDFT and identify kp, alpha")
    model_opt(ft)
    ft.add_argument("--measured", required=True,
                    help="CSV: frequency_hz, gain_rad_per_mps2, phase_deg[, task]")
    ft.add_argument("--kp-min", type=float, default=0.0)
    ft.add_argument("--kp-max", type=float, default=2.0)
    ft.add_argument("--alpha-min", type=float, default=0.5)
    ft.add_argument("--alpha-max", type=float, default=8.0)
    ft.add_argument("--grid", type=int, default=4, help="coarse grid points per parameter")
    ft.add_argument("--a0", help="fixed activations instead of the optimiser (much faster)")
    ft.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    ft.add_argument("--out", default="results/fit")
    ft.set_defaults(fn=cmd_fit)

    rp = sub.add_parser("reproduce", help="the chapter's figure analogs and a claims report")
    model_opt(rp)
    rp.add_argument("--freqs", default="0.8:8:20")
    rp.add_argument("--out", default="results/reproduce")
    rp.set_defaults(fn=cmd_reproduce)

    po = sub.add_parser("population", help="BDFT envelope over sampled pilots")
    model_opt(po)
    po.add_argument("--n", type=int, default=10, help="number of pilots")
    po.add_argument("--kp", type=float, default=0.5)
    po.add_argument("--kv", type=float, default=0.0)
    po.add_argument("--alpha", type=float, default=1.0)
    po.add_argument("--freqs", default="0.8:8:12")
    po.add_argument("--a0", help="fixed activations for every pilot (default: optimise each)")
    po.add_argument("--mass-cv", type=float, default=0.15, help="log-normal sigma of body mass")
    po.add_argument("--stiffness-cv", type=float, default=0.30, help="sigma of joint stiffness/damping")
    po.add_argument("--strength-cv", type=float, default=0.20, help="sigma of muscle strength")
    po.add_argument("--seed", type=int, default=0)
    po.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    po.add_argument("--out", default="results/population")
    po.set_defaults(fn=cmd_population)

    c = sub.add_parser("curves", help="Hill force-length and force-velocity curves (Fig. 3-10)")
    c.add_argument("--out", default="results/muscle_curves.png")
    c.set_defaults(fn=cmd_curves)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except UserError as exc:
        print(f"pilotbdft: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pilotbdft: interrupted; finished frequencies are kept, rerun to continue",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
