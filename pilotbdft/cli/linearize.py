"""`pilotbdft linearize`: the pilot as a state-space model (.npz, .mat) at a setting."""
from __future__ import annotations

import sys

from pilotbdft.cli._common import UserError, wrote
from pilotbdft.cli._rpc_options import job_inputs, one_setting, setting_parser


def run(args):
    """Parse, run the linearize job, report."""
    from pilotbdft.jobs.linearize import StateSpaceOptions, run_linearize
    setting = one_setting(args, "linearize")
    params, out, activations = job_inputs(args)
    print(f"linearising kp={setting.kp:g}, alpha={setting.alpha:g} ...", file=sys.stderr)
    options = StateSpaceOptions(None if args.reduce == "none" else args.reduce, args.order, args.max_hz)
    try:
        sys_ = run_linearize(params, setting, activations=activations, options=options, out=out)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    red = getattr(sys_, "reduction", None)
    note = f", {red.method}: error bound {red.error_bound:.3g}, measured {red.error_measured:.3g}" if red else ""
    print(f"{sys_.nstates} states, {sys_.ninputs} inputs, {sys_.noutputs} outputs{note}")
    return wrote(out, ["pilot.npz", "pilot.mat", "linearize.json"])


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
