"""`pilotbdft linearize`: the pilot as a state-space model (.npz, .mat) at a setting."""
from __future__ import annotations

import sys

from pilotbdft.analysis.linear.check import CHECK_GAIN_TOL
from pilotbdft.cli._common import UserError, checked, wrote
from pilotbdft.cli._rpc_options import job_inputs, one_setting, setting_parser


def run(args):
    """Parse, run the linearize job, report."""
    from pilotbdft.jobs.linearize import run_linearize
    setting = one_setting(args, "linearize")
    params, out, activations = job_inputs(args)
    options = _reduction(args, params)
    amplitude = None if args.amplitude is None else checked(args.amplitude, "amplitude", "--amplitude")
    if sys.stderr.isatty():
        print(f"linearising kp={setting.kp:g}, alpha={setting.alpha:g} ...", file=sys.stderr)
    try:
        sys_ = run_linearize(params, setting, activations=activations, options=options, out=out,
                             amplitude=amplitude)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    red = getattr(sys_, "reduction", None)
    _kept_what_was_asked(args, sys_, out)
    note = f", {red.method}: error bound {red.error_bound:.3g}, measured {red.error_measured:.3g}" if red else ""
    print(f"{sys_.nstates} states, {sys_.ninputs} inputs, {sys_.noutputs} outputs{note}")
    if sys_.describing is not None:
        d = sys_.describing
        worst = d.get("max_gain_relative_difference")
        print(f"describing-function pilot at {amplitude:g} m/s^2: "
              + (d["verdict"] if worst is None else
                 f"the linear pilot's gain {d['verdict']} (within {100 * CHECK_GAIN_TOL:g} %?), "
                 f"largest difference {100 * worst:.2g} %"))
    return wrote(out, ["pilot.npz", "pilot.mat", "linearize.json"]
                 + ["pilot_describing.npz"] * (sys_.describing_frd is not None))


def _reduction(args, params):
    """StateSpaceOptions of --reduce, --order, --max-hz, each checked before any work:
    --order within 1..n (n: the states the model generates), --max-hz > 0."""
    from pilotbdft.jobs.linearize import StateSpaceOptions
    from pilotbdft.pilot.assembly import build_pilot_model
    for opt, value, method in (("--order", args.order, "balanced"), ("--max-hz", args.max_hz, "modal")):
        if value is not None and args.reduce != method:
            raise UserError(f"{opt} belongs to --reduce {method} (given --reduce {args.reduce})")
    if args.order is not None:
        n = build_pilot_model(params).equations().nx
        if not 1 <= args.order <= n:
            raise UserError(f"--order {args.order}: must lie in 1..{n} (states of the model; "
                            "balanced truncation keeps at most those of its minimal realisation)")
    max_hz = None if args.max_hz is None else checked(args.max_hz, "max_hz")
    return StateSpaceOptions(None if args.reduce == "none" else args.reduce, args.order, max_hz)


def _kept_what_was_asked(args, sys_, out):
    """Refuse (and remove the files just written) a reduction that kept fewer states than
    asked: an --order above the minimal realisation's, or a --max-hz below every mode."""
    from pathlib import Path
    red = getattr(sys_, "reduction", None)
    problem = None
    if red is not None and args.order is not None and red.order < args.order:
        problem = (f"--order {args.order}: must lie in 1..{len(red.hankel_singular_values)} "
                   "(the states of the minimal realisation at this setting)")
    elif red is not None and red.method == "modal" and sys_.nstates == 0:
        problem = (f"--max-hz {args.max_hz or 50:g}: keeps no mode (give at least the lowest "
                   "mode's frequency; `--reduce minimal` lists the modes in linearize.json)")
    if problem:
        for name in ("pilot.npz", "pilot.mat", "linearize.json"):
            Path(out, name).unlink(missing_ok=True)
        raise UserError(problem + "; nothing written")


def register(sub):
    """Add this command's parser."""
    p = setting_parser(sub, "linearize", help="the pilot as a state-space model (python-control, .npz, .mat)",
                       description="Linearise the pilot at the static equilibrium of one setting. "
                                   "Example: pilotbdft linearize --kp 0.5 --alpha 1 --reduce balanced --order 8",
                       kp_help="reflex gain (default 0.5)",
                       alpha_help="shoulder/wrist stiffness-damping factor (default 1)",
                       out="results/linearize", fn=run)
    p.add_argument("--reduce", default="minimal", choices=["none", "minimal", "balanced", "modal"],
                   help="model reduction (minimal: drops the neutral redundant coordinates)")
    p.add_argument("--order", type=int, help="balanced truncation: states kept")
    p.add_argument("--max-hz", type=float, help="modal: keep modes below this frequency (default 50 Hz)")
    p.add_argument("--amplitude", type=float, metavar="A",
                   help="also the describing-function pilot at lateral amplitude A (m/s^2), by harmonic "
                        "balance at 13 frequencies 0.5-8 Hz: pilot_describing.npz and linearize.json")
