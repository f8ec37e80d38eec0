"""Hill force-length and force-velocity curves (Fig. 3-10)."""
from __future__ import annotations

from pathlib import Path



def run(args):
    """`pilotbdft curves`: parse, run the job, report."""
    from ..analysis.plots import muscle_curves
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    muscle_curves(args.out)
    print(f"wrote {args.out}")
    return 0


def register(sub):
    """Add this command's parser."""
    c = sub.add_parser("curves", help="Hill force-length and force-velocity curves (Fig. 3-10)")
    c.add_argument("--out", default="results/muscle_curves.png")
    c.set_defaults(fn=run)
