"""The chapter's findings under each reading of its ambiguities, decided by stated rules."""
from __future__ import annotations

import sys
from pathlib import Path

from pilotbdft.cli._cost import estimate, yes_opt
from pilotbdft.cli._common import command, UserError, load_params, out_folder, progress

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft claims`: parse, run the claims job, print the table."""
    from pilotbdft.analysis.claims import READINGS
    from pilotbdft.jobs.claims import run_claims
    names = {r.name: r for r in READINGS}
    chosen = [s.strip() for s in args.readings.split(";")] if args.readings else list(names)
    unknown = [n for n in chosen if n not in names]
    if unknown:
        raise UserError(f"--readings: unknown reading '{unknown[0]}' (known: {'; '.join(names)})")
    out = out_folder(args.out)
    params = load_params(args)
    estimate(args, f"claims ({len(chosen)} readings)", len(chosen), "claims reading")
    run_claims(out, params=params, readings=[names[n] for n in chosen],
               log=lambda s: print(s, file=sys.stderr, flush=True),
               harmonics=not args.no_harmonics, progress=progress)
    print(Path(out, "claims.md").read_text())
    print(f"claims.json, claims.csv, claims.md and claims_numbers.json in {out}/ "
          "(finished units in results.sqlite; a rerun reuses them)")
    return 0


def register(sub):
    """Add this command's parser."""
    c = command(sub, "claims", run, "verdicts on the chapter's findings under each reading", yes_opt)
    c.add_argument("--model", help="pilot data file (TOML); default: the bundled pilot")
    c.add_argument("--readings", help="';'-separated reading names (default: all), e.g. "
                   "'default;reflex=reference'")
    c.add_argument("--no-harmonics", action="store_true",
                   help="skip the nonlinear sweeps (the harmonics finding is then not evaluated)")
    c.add_argument("--out", default="results/claims", help="output directory")
