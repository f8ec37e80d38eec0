"""Options shared by the `linearize` and `rpc` commands: the setting and the activations."""
from __future__ import annotations

from pilotbdft.cli._common import (UserError, activations_of, command, load_params, model_opt, out_folder,
                      settings_of)

__all__ = ["setting_opts", "settings_of", "check_a0", "setting_parser", "one_setting",
           "job_inputs"]


def setting_parser(sub, name, *, help, description, kp_help, alpha_help, out, fn):
    """A command's parser with --model, the setting options and --out; the caller adds
    its own options to the returned parser."""
    p = command(sub, name, fn, help, model_opt, lambda sp: setting_opts(sp, kp_help, alpha_help),
                description=description)
    p.add_argument("--out", default=out, help="output directory")
    return p


def one_setting(args, what, default=(0.5, 1.0)):
    """The single Setting of a command that takes one (kp, alpha)."""
    setting, *rest = settings_of(args, [default])
    if rest:
        raise UserError(f"{what} takes one setting: give one --kp and one --alpha")
    return setting


def job_inputs(args):
    """(params, out folder, Activations), checked before any work (--a0 too)."""
    out = out_folder(args.out)
    params = load_params(args)
    check_a0(args, params)
    return params, out, activations_of(args)


def setting_opts(sp, kp_help, alpha_help):
    """--kp --alpha --kv --a0 --cache."""
    sp.add_argument("--kp", help=kp_help)
    sp.add_argument("--alpha", help=alpha_help)
    sp.add_argument("--kv", default="0", help="reflex gain on lengthening speed")
    sp.add_argument("--a0", help="activations: one value, a comma list, or a JSON/CSV file "
                                 "(default: optimised by eq. 59 and kept in the result store; "
                                 "rpc --population: the base pilot's optimum for every pilot, "
                                 "or 'per-pilot' to optimise each)")
    sp.add_argument("--cache", help="folder whose result store holds optimised activations (default OUT)")


def check_a0(args, params):
    """Refuse a bad --a0 before any work (the job parses it again, the same way);
    "per-pilot" is a policy of `rpc --population` only."""
    from pilotbdft.jobs.activations import parse_a0
    if args.a0 == "per-pilot":
        if getattr(args, "population", None) is None:
            raise UserError("--a0 per-pilot belongs to rpc --population")
        return
    parse_a0(args.a0, [mu.label for mu in params.enabled_muscles])
