"""The chapter's figure analogs and a claims report."""
from __future__ import annotations

import sys
from pathlib import Path

from pilotbdft.cli._common import command, freqs_of, load_params, model_opt, out_folder, progress

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft reproduce`: run the job (resumable), print the report."""
    from pilotbdft.jobs.reproduce import run_reproduce
    freqs, out = freqs_of(args), out_folder(args.out)
    path = run_reproduce(out, freqs, load_params(args), log=lambda s: print(s, file=sys.stderr),
                         progress=progress, claims=not args.no_claims)
    print(Path(path).read_text())
    print(f"figures and report in {out}/ (finished units in results.sqlite; a rerun reuses them)")
    return 0


def register(sub):
    """Add this command's parser."""
    rp = command(sub, "reproduce", run, "the chapter's figure analogs and a claims report", model_opt)
    rp.add_argument("--freqs", default="0.8:8:20")
    rp.add_argument("--no-claims", action="store_true",
                    help="skip the claims study (its verdicts then read 'not evaluated')")
    rp.add_argument("--out", default="results/reproduce")
