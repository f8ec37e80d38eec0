"""The chapter's figure analogs and a claims report."""
from __future__ import annotations

import sys
from pathlib import Path

from ._common import load_params, freqs_of, progress, model_opt


def run(args):
    """`pilotbdft reproduce`: parse, run the job, report."""
    from ..analysis.report import reproduce
    from ..pilot.assembly import build_pilot_model
    params = load_params(args)
    path = reproduce(build_pilot_model(params), build_pilot_model(params, with_pilot=False),
                     args.out, freqs_of(args),
                     log=lambda s: print(s, file=sys.stderr),
                     progress_factory=lambda n, d: progress(n, d))
    print(Path(path).read_text())
    print(f"figures and report in {args.out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    rp = sub.add_parser("reproduce", help="the chapter's figure analogs and a claims report")
    model_opt(rp)
    rp.add_argument("--freqs", default="0.8:8:20")
    rp.add_argument("--out", default="results/reproduce")
    rp.set_defaults(fn=run)
