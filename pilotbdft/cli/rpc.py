"""`pilotbdft rpc`: pilot-vehicle coupling (PAO) margins per setting; with --map over a
(kp, alpha) grid, with --describing against the excitation amplitude (limit cycles), with
--population N over sampled pilots."""
from __future__ import annotations

import json
import sys

from pilotbdft.cli._common import UserError, checked, checked_list, floats, progress, refuse_repeats, wrote
from pilotbdft.cli._cost import estimate, yes_opt
from pilotbdft.cli._rpc_options import job_inputs, one_setting, setting_parser, settings_of
from pilotbdft.cli._sample_options import sample_given, sample_of, sample_opts, strength_law_of

MAP_KPS, MAP_ALPHAS = (0.0, 0.5, 1.25), (1.0, 3.0, 5.0)


def _vehicle(args):
    from pilotbdft.vehicle import VehicleError, load_vehicle
    try:
        return load_vehicle(args.vehicle)
    except VehicleError as exc:
        raise UserError(f"--vehicle: {exc}") from None


_AMPLITUDE_HELP = ("the gain margin at lateral specific-force amplitude A (m/s^2): the gearing at which "
                   "an oscillation of that amplitude is sustained, from harmonic balance")
_CLOSED_HELP = ("--describing: solve each limit cycle again with the loop closed on every harmonic, "
                "and check it on the coupled time simulation")
_REST_HELP = ("--describing --closed-loop: also simulate the coupled loop S seconds from rest "
              "(stick displaced 0.01 rad) and report where it goes")


def _closed_loop_opts(p):
    p.add_argument("--amplitude", type=float, metavar="A", help=_AMPLITUDE_HELP)
    p.add_argument("--closed-loop", action="store_true", help=_CLOSED_HELP)
    p.add_argument("--from-rest", type=float, metavar="S", help=_REST_HELP)


def _check_mode_options(args):
    """Options that belong to one mode are refused in the others (not silently ignored)."""
    if args.amplitude is not None and (args.describing or args.map or args.population is not None):
        raise UserError("--amplitude is a mode of its own (the margin at that amplitude); for "
                        "several amplitudes use --describing --amplitudes")
    given = [(o, "describing") for o in ("amplitudes", "freqs", "gearing", "from_rest")
             if getattr(args, o) is not None] + [("closed_loop", "describing")] * bool(args.closed_loop)
    given += [(o[2:], "population") for o in sample_given(args)]
    for opt, mode in given:
        if not ((args.describing or (args.amplitude is not None and opt == "freqs"))
                if mode == "describing" else args.population is not None):
            raise UserError(f"--{opt.replace('_', '-')} belongs to --{mode}")


def _margins(args, veh, params, out, activations):
    from pilotbdft.jobs.rpc import run_rpc
    settings = settings_of(args)
    print(f"vehicle: {veh.name}; {len(settings)} setting(s) ...", file=sys.stderr)
    with progress(len(settings), "settings", "setting") as bar:
        ds = run_rpc(params, vehicle=veh, settings=settings, activations=activations, out=out,
                     progress=bar)
    for i, s in enumerate(ds["setting"].values):
        print(f"{s}: {'stable' if ds['stable'].values[i] else 'UNSTABLE'}, gain margin "
              f"{float(ds['gain_margin'][i]):.4g} (critical gearing {float(ds['critical_gearing'][i]):.4g} "
              f"{veh.gearing_unit}) at {float(ds['critical_frequency'][i]):.3g} Hz, "
              f"delay margin {float(ds['delay_margin'][i]):.3g} s")
        if int(ds["muscles_on_kink"][i]):
            print(f"  {int(ds['muscles_on_kink'][i])} muscles on the reflex kink: describing slopes "
                  "(the linear pilot's rule, checked against harmonic balance in margins.json)")
    return ["margins.json", "margins.csv", "loop.nc", "nyquist.png", "bode.png"] + \
        (["seat_height.png"] if "seat_height" in ds.coords else [])


def _map(args, veh, params, out, activations):
    from pilotbdft.jobs.rpc import rpc_map
    kps = _grid(args.kp, "kp", MAP_KPS)
    alphas = _grid(args.alpha, "alpha", MAP_ALPHAS)
    with progress(len(kps) * len(alphas), "(kp, alpha) cells", "cell") as bar:
        ds = rpc_map(params, vehicle=veh, kps=kps, alphas=alphas, kv=checked(args.kv, "kv"),
                     activations=activations, out=out, progress=bar)
    print("gain margin (x nominal gearing); rows kp, columns alpha " + " ".join(f"{a:g}" for a in alphas))
    for i, kp in enumerate(kps):
        print(f"kp {kp:g}: " + " ".join(f"{v:.3g}" for v in ds["gain_margin"].values[i]))
    return ["margin_map.nc", "margin_map.png"]


def _grid(text, name, default):
    """A checked comma list, or `default` when the option was not given."""
    return list(default) if text is None else checked_list(text, name)


def _describing(args, veh, params, out, activations):
    from pilotbdft.jobs.rpc_describing import AMPLITUDES, DescribingOptions, rpc_describing
    named = args.amplitude is not None   # rpc --amplitude A: the margin at that amplitude
    setting = one_setting(args, "rpc --amplitude" if named else "rpc --describing")
    if named:
        amps, gearings = [checked(args.amplitude, "amplitude", "--amplitude")], []
    else:
        amps = [checked(a, "amplitude", "--amplitudes") for a in floats(args.amplitudes, "amplitudes")] \
            if args.amplitudes else list(AMPLITUDES)
        gearings = _positive(args.gearing, "gearing") if args.gearing else None
    freqs = _freqs(args.freqs)
    rest = args.from_rest or 0.0
    if rest and not args.closed_loop:
        raise UserError("--from-rest: needs --closed-loop")
    if not (0 <= rest <= 3600):
        raise UserError(f"--from-rest: seconds in [0, 3600], got {rest:g}")
    n = len(amps) * (len(freqs) if freqs is not None else 9)
    with progress(n, "nonlinear sweeps", "sweep") as bar:
        try:
            df = rpc_describing(params, vehicle=veh, setting=setting, activations=activations,
                                options=DescribingOptions(amps, freqs, gearings,
                                                          closed_loop=args.closed_loop or named,
                                                          from_rest_s=rest),
                                out=out, progress=bar)
        except ValueError as exc:
            raise UserError(f"rpc --describing: {exc}") from None
    _report_describing(json.loads(df.attrs["summary"]))
    return ["describing.nc", "limit_cycles.json", "describing.png"]


def _freqs(text):
    if text is None:
        return None
    from pilotbdft.analysis.steady.marching import parse_freqs
    try:
        return refuse_repeats(parse_freqs(text))
    except ValueError as exc:
        raise UserError(f"--freqs: {exc}") from None


def _positive(text, name):
    vals = floats(text, name)
    if not all(v > 0 for v in vals):
        raise UserError(f"--{name}: factors on the nominal gearing must be > 0, got '{text}'")
    return vals


def _num(v, fmt=".4g"):
    return "n/a" if v is None else format(v, fmt)


def _report_describing(s):
    print(f"linear gain margin {_num(s['linear']['gain_margin'])} at "
          f"{_num(s['linear']['critical_frequency_hz'], '.3g')} Hz")
    for b in s["balance"]:
        print(f"A = {b['amplitude_mps2']:g} m/s^2: balance at gearing x{_num(b['gearing_factor'])}, "
              f"{_num(b['frequency_hz'], '.3g')} Hz, stick {_num(b['stick_amplitude_rad'], '.3g')} rad")
        if b.get("closed_loop"):
            c = b["closed_loop"]
            print(f"  closed loop: gearing x{_num(c['gearing_factor'])} (gain margin at this amplitude), "
                  f"{_num(c['frequency_hz'], '.4g')} Hz{'' if c['converged'] else ' (not converged)'}")
    d = s["departure"]
    print("balance gearing within the rule of the linear one over the swept amplitudes" if d is None else
          f"from A = {d['amplitude_mps2']:g} m/s^2 (stick {_num(d['stick_amplitude_rad'], '.3g')} rad) "
          f"the balance gearing x{_num(d['gearing_factor'])} departs from the linear one ({d['rule']})")
    for g in s["gearings"]:
        cycles = "; ".join(f"{'stable' if c['stable'] else 'unstable'} limit cycle A = "
                           f"{c['amplitude_mps2']:.3g} m/s^2, stick {c['stick_amplitude_rad']:.3g} rad, "
                           f"{c['frequency_hz']:.3g} Hz" for c in g["limit_cycles"]) or "no limit cycle in the swept amplitudes"
        print(f"gearing x{g['gearing_factor']:.3g}: {cycles}")
        for c in g.get("closed_loop", []):
            chk = c["coupled_check"]
            print(f"  closed loop: A = {c['amplitude_mps2']:.4g} m/s^2, stick {c['stick_amplitude_rad']:.4g} "
                  f"rad, {c['frequency_hz']:.4g} Hz{'' if c['converged'] else ' (not converged)'}; "
                  f"coupled simulation on it over {chk['periods']} periods: "
                  f"{100 * chk['relative_change']:+.2f} %")
            if "from_rest" in c:
                r = c["from_rest"]
                print(f"  from rest ({r['duration_s']:g} s): A = {r['amplitude_mean_mps2']:.4g} m/s^2 "
                      f"over the last quarter, spread {100 * r['relative_spread']:.1f} %")


def _population(args, veh, params, out, activations):
    from pilotbdft.jobs._base import BasePilot
    from pilotbdft.jobs.rpc_population import rpc_population
    setting = one_setting(args, "rpc --population")
    if not 1 <= args.population <= 10000:
        raise UserError(f"--population {args.population}: must lie in [1, 10000] pilots")
    sample = sample_of(args, args.population, "rpc --population")
    estimate(args, f"rpc --population {args.population}", args.population,
             "rpc population pilot" + (" (a0 per pilot)" if args.a0 == "per-pilot" else ""))
    with progress(args.population, "pilots", "pilot") as bar:
        ds = rpc_population(sample, vehicle=veh, setting=setting, activations=activations,
                            base=BasePilot(params, strength_law_of(args)), out=out, progress=bar)
    s = json.loads(ds.attrs["summary"])
    u, q = s["unstable"], s["gain_margin"]["quantiles"]
    print(f"{s['n_evaluated']}/{s['n_pilots']} pilots evaluated; unstable at the nominal gearing: "
          f"{u['unstable']}/{u['n']} ({_num(u['fraction'], '.1%')}, 95 % CI {_num(u['ci_low'], '.1%')}"
          f"-{_num(u['ci_high'], '.1%')})")
    print(f"gain margin median {_num(q[2], '.3g')} (5-95 %: {_num(q[0], '.3g')}-{_num(q[-1], '.3g')}); "
          f"base pilot {_num(s['nominal'].get('gain_margin'), '.3g')}")
    return [f"population_margins.{x}" for x in ("nc", "csv", "json", "png")]


def run(args):
    """Parse, run the margins, map, describing-function or population job, report."""
    _check_mode_options(args)
    veh = _vehicle(args)
    params, out, activations = job_inputs(args)
    mode = _map if args.map else _describing if args.describing or args.amplitude is not None else \
        _population if args.population is not None else _margins
    return wrote(out, mode(args, veh, params, out, activations))


def register(sub):
    """Add this command's parser."""
    p = setting_parser(sub, "rpc", help="pilot-vehicle coupling margins (gain/phase margin, critical gearing)",
                       description="Close the loop stick -> vehicle -> specific force -> pilot BDFT -> "
                                   "stick and report its margins. Examples: pilotbdft rpc --out results/rpc; "
                                   "pilotbdft rpc --map; pilotbdft rpc --describing --amplitudes 0.05,1,4; "
                                   "pilotbdft rpc --population 20 --seed 1",
                       kp_help="reflex gain(s) (default: the chapter's two settings; --map: 0,0.5,1.25; "
                               "--describing, --population: one value, 0.5)",
                       alpha_help="stiffness-damping factor(s); every (kp, alpha) combination is run "
                                  "(--map default 1,3,5; --describing, --population: one value, 1)",
                       out="results/rpc", fn=run)
    p.add_argument("--vehicle", help="vehicle file (.toml, .npz, .mat); default: the shipped example hover model")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--map", action="store_true", help="gain margin over the (kp, alpha) grid: margin_map.nc/.png")
    mode.add_argument("--describing", action="store_true",
                      help="describing function from nonlinear sweeps, harmonic balance and limit cycles")
    mode.add_argument("--population", type=int, metavar="N", help="margins over N sampled pilots (ANSUR II, "
                      "default scatter): the unstable fraction at the nominal gearing and quantiles")
    p.add_argument("--amplitudes", help="--describing: lateral specific-force amplitudes, m/s^2 "
                                        "(default 0.05,0.3,1,2,4,8)")
    p.add_argument("--freqs", help="--describing: sweep frequencies, Hz, lo:hi:n or a list (default 9 "
                                   "over 0.75-1.25 x the linear critical frequency)")
    p.add_argument("--gearing", help="--describing: gearing factors (x nominal) for limit cycles "
                                     "(default 1 and 1.1, 1.3 x the linear gain margin)")
    _closed_loop_opts(p)
    sample_opts(p, "--population: ")
    yes_opt(p)
