"""Identify (kp, alpha) from a measured BDFT, with 95 % intervals and warnings."""
from __future__ import annotations

import sys


from pilotbdft.cli._cost import estimate, yes_opt
from pilotbdft.cli._common import checked, command, UserError, floats, load_params, model_opt


def _report(task, est):
    print(f"{task}: " + est.summary().replace("\nwarning:", f"\n  {task} warning:"), file=sys.stderr)


def run(args):
    """`pilotbdft fit`: parse, run the job, report; exit 1 when a fit carries warnings."""
    from pilotbdft.jobs.activations import DEFAULT_A0
    from pilotbdft.jobs.fit import run_fit
    if args.design is not None:
        return _design(args)
    meas = _measured_and_checked(args)
    a0 = "optimised" if args.optimise_a0 else [checked(v, "a0") for v in floats(args.a0 or str(DEFAULT_A0), "a0")]
    ds = run_fit(meas, args.out, load_params(args), a0=a0, forward=args.forward,
             amplitude=args.amplitude, progress=_report,
             kp_bounds=(args.kp_min, args.kp_max), alpha_bounds=(args.alpha_min, args.alpha_max),
             grid=(args.grid, args.grid), gain_sigma=args.gain_sigma,
             phase_sigma_deg=args.phase_sigma, use_phase=not args.no_phase,
             max_evaluations=args.max_evaluations, interval=args.interval,
             nuisance=tuple(k for k in ("gain_scale", "phase_offset", "delay") if getattr(args, k)),
             a0_check=not args.no_a0_check)
    _print_estimates(ds)
    print(f"wrote fit_estimates.csv, fit.csv, fit.json and fit.png in {args.out}/")
    return 1 if any(str(w) for w in ds["warnings"].values) else 0


def _design(args):
    """`fit --design N`: the D-optimal frequencies and the expected interval widths."""
    from pilotbdft.analysis.identification.fit import NoiseModel
    from pilotbdft.jobs.fit import run_design
    at, band = floats(args.design_at, "design-at"), floats(args.design_band, "design-band")
    if not (1 <= args.design <= 40 and len(at) == 2 and at[0] >= 0 < at[1]
            and len(band) == 2 and 0 < band[0] < band[1]):
        raise UserError("need 1 <= --design <= 40, --design-at KP,ALPHA (kp >= 0, alpha > 0) "
                        "and --design-band LO,HI (0 < LO < HI, Hz)")
    d = run_design(args.out, args.design, tuple(at), tuple(band), load_params(args),
                   noise=NoiseModel(args.gain_sigma, args.phase_sigma, not args.no_phase))
    for name, r in (("D-optimal", d), ("log-spaced", d["log_spaced"])):
        print(f"{name}: {', '.join(f'{f:.3g}' for f in r['frequencies_hz'])} Hz -> expected 95 % "
              f"half-widths kp +-{r['kp_halfwidth']:.3g}, alpha +-{100 * r['alpha_halfwidth_relative']:.3g} %")
    print(f"wrote design.json and design.csv in {args.out}/")
    return 0


def _measured_and_checked(args):
    """The measured BDFT of --measured, after checking the fit's bounds and noise options."""
    from pilotbdft.analysis.identification.measured import MeasuredDataError, read_measured
    if not args.measured:
        raise UserError("fit: need --measured FILE (or --design N to plan the frequencies)")
    try:
        meas = read_measured(args.measured)
    except MeasuredDataError as exc:
        raise UserError(f"--measured: {exc}") from None
    bounds = [checked(getattr(args, n), n.split("_")[0], "--" + n.replace("_", "-"))
              for n in ("kp_min", "kp_max", "alpha_min", "alpha_max")]
    if not (bounds[0] < bounds[1] and bounds[2] < bounds[3]):
        raise UserError("need --kp-min < --kp-max and 0 < --alpha-min < --alpha-max")
    for name in ("gain_sigma", "phase_sigma", "amplitude", "max_evaluations"):
        checked(getattr(args, name), name)
    if args.grid < 2:
        raise UserError(f"--grid {args.grid}: --grid >= 2 start points per parameter")
    linear = args.forward != "nonlinear"
    tasks = len(set(meas.task.tolist()))
    estimate(args, f"fit --grid {args.grid}", tasks * (args.grid ** 2 + args.max_evaluations),
             f"fit evaluation ({'linear' if linear else 'nonlinear'} forward)",
             1.0 if linear else len(meas.frequency_hz) / tasks / 3)
    return meas


def _print_estimates(ds):
    """kp and alpha per task with their 95 % intervals, or one line when the stick alone
    explains the data as well (`analysis.identification.null`)."""
    from pilotbdft.analysis.identification.null import AIC_MARGIN, NO_PILOT
    for task in ds["task"].values:
        r = ds.sel(task=task)
        if str(r.pilot_detected.values) == "no":
            print(f"{task}: {NO_PILOT} (delta AIC {float(r.stick_alone_delta_aic):.3g}, not above "
                  f"{AIC_MARGIN:g}); exit code 1")
            continue
        print(f"{task}: kp = {float(r.kp):.3f} [{float(r.kp_low):.3f}, {float(r.kp_high):.3f}], "
              f"alpha = {float(r.alpha):.3f} [{float(r.alpha_low):.3f}, {float(r.alpha_high):.3f}] (95 %)")


def register(sub):
    """Add this command's parser."""
    ft = command(sub, "fit", run, "identify kp, alpha from a measured BDFT (with intervals)", model_opt, yes_opt,
                 description="Identify (kp, alpha) per task with 95 %% intervals; exit code 1 "
                             "when a fit carries warnings (bound, cap, misfit), among them "
                             "'not identifiable': the model does not explain the data, or "
                             "the stick alone (no pilot) explains them as well by AIC.")
    ft.add_argument("--measured", help="CSV: frequency_hz, gain_rad_per_mps2, phase_deg[, task]")
    _identification_options(ft)
    ft.add_argument("--kp-min", type=float, default=0.0)
    ft.add_argument("--kp-max", type=float, default=2.0)
    ft.add_argument("--alpha-min", type=float, default=0.5)
    ft.add_argument("--alpha-max", type=float, default=8.0)
    ft.add_argument("--grid", type=int, default=4, help="start grid points per parameter")
    ft.add_argument("--gain-sigma", type=float, default=0.05,
                    help="gain noise, standard deviation of ln gain (0.05 = 5 %%)")
    ft.add_argument("--phase-sigma", type=float, default=5.0, help="phase noise, deg")
    ft.add_argument("--no-phase", action="store_true", help="fit the gain only")
    ft.add_argument("--forward", choices=("auto", "linear", "nonlinear"), default="auto",
                    help="model in the fit: linearised (checked against the sweep), or sweep")
    ft.add_argument("--amplitude", type=float, default=1.0, help="measurement amplitude, m/s^2")
    ft.add_argument("--max-evaluations", type=int, default=60, help="cap of the refinement")
    ft.add_argument("--a0", help="fixed activations: one value or a list (default 0.05)")
    ft.add_argument("--optimise-a0", action="store_true",
                    help="optimised a0 at the first estimate, then refit once")
    ft.add_argument("--out", default="results/fit")


def _identification_options(ft):
    """Intervals, nuisance parameters, the a0 check and the design of an experiment."""
    ft.add_argument("--interval", choices=("profile", "wald"), default="profile",
                    help="95 %% intervals: profile likelihood, or quadratic (Wald)")
    ft.add_argument("--gain-scale", action="store_true", help="fit a gain scale (calibration) too")
    ft.add_argument("--phase-offset", action="store_true", help="fit a constant phase offset too")
    ft.add_argument("--delay", action="store_true", help="fit a pure delay too (not with --phase-offset)")
    ft.add_argument("--no-a0-check", action="store_true",
                    help="skip the fit under optimised a0 that tests the fixed-a0 assumption")
    ft.add_argument("--design", type=int, metavar="N",
                    help="recommend N frequencies (D-optimal) and their expected interval widths")
    ft.add_argument("--design-at", default="0.5,1.0", help="--design: planning guess KP,ALPHA")
    ft.add_argument("--design-band", default="0.5,12", help="--design: candidate band LO,HI Hz")
