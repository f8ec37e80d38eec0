"""`pilotbdft linearize`: the pilot as a state-space model (.npz, .mat) at a setting."""
from __future__ import annotations

import sys

from ._common import UserError, load_params, model_opt, out_folder
from ._rpc_options import check_a0, kv_of, setting_opts, settings_of


def run(args):
    """Parse, run the linearize job, report."""
    from ..jobs.linearize import run_linearize
    (kp, alpha), *rest = settings_of(args, [(0.5, 1.0)])
    if rest:
        raise UserError("linearize takes one setting: give one --kp and one --alpha")
    out, kv = out_folder(args.out), kv_of(args)
    params = load_params(args)
    check_a0(args, params)
    print(f"linearising kp={kp:g}, alpha={alpha:g} ...", file=sys.stderr)
    try:
        sys_ = run_linearize(params, kp=kp, alpha=alpha, kv=kv, a0=args.a0,
                         reduce_to=None if args.reduce == "none" else args.reduce,
                         order=args.order, max_hz=args.max_hz, out=out,
                         store_dir=args.cache and out_folder(args.cache, "--cache"))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    red = getattr(sys_, "reduction", None)
    note = f", {red.method}: error bound {red.error_bound:.3g}, measured {red.error_measured:.3g}" if red else ""
    print(f"{sys_.nstates} states, {sys_.ninputs} inputs, {sys_.noutputs} outputs{note}; "
          f"wrote pilot.npz, pilot.mat, linearize.json in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    p = sub.add_parser("linearize", help="the pilot as a state-space model (python-control, .npz, .mat)",
                       description="Linearise the pilot at the static equilibrium of one setting. "
                                   "Example: pilotbdft linearize --kp 0.5 --alpha 1 --reduce balanced --order 8")
    model_opt(p)
    setting_opts(p, "reflex gain (default 0.5)", "shoulder/wrist stiffness-damping factor (default 1)")
    p.add_argument("--reduce", default="minimal", choices=["none", "minimal", "balanced", "modal"],
                   help="model reduction (default minimal: drops the neutral redundant coordinates)")
    p.add_argument("--order", type=int, help="balanced truncation: states kept")
    p.add_argument("--max-hz", type=float, help="modal: keep modes below this frequency (default 50 Hz)")
    p.add_argument("--out", default="results/linearize", help="output directory (default results/linearize)")
    p.set_defaults(fn=run)
