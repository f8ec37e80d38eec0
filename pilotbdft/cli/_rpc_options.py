"""Options shared by the `linearize` and `rpc` commands: the setting and the activations."""
from __future__ import annotations

import itertools

from ._common import DEFAULT_SETTINGS, checked, checked_list

__all__ = ["setting_opts", "settings_of", "kv_of", "check_a0"]


def setting_opts(sp, kp_help, alpha_help):
    """--kp --alpha --kv --a0 --cache."""
    sp.add_argument("--kp", help=kp_help)
    sp.add_argument("--alpha", help=alpha_help)
    sp.add_argument("--kv", default="0", help="reflex gain on lengthening speed (default 0)")
    sp.add_argument("--a0", help="activations: one value, a comma list, or a JSON/CSV file "
                                 "(default: optimised by eq. 59 and kept in the result store)")
    sp.add_argument("--cache", help="folder whose result store holds optimised activations (default OUT)")


def settings_of(args, default=DEFAULT_SETTINGS):
    """Every (kp, alpha) combination of --kp and --alpha, or `default` when neither is given."""
    if args.kp is None and args.alpha is None:
        return list(default)
    return list(itertools.product(checked_list(args.kp or "0.5", "kp"),
                                  checked_list(args.alpha or "1", "alpha")))


def kv_of(args):
    """--kv, checked."""
    return checked(args.kv, "kv")


def check_a0(args, params):
    """Refuse a bad --a0 before any work (the job parses it again, the same way)."""
    from ..jobs.activations import parse_a0
    parse_a0(args.a0, [mu.label for mu in params.enabled_muscles])
