"""Hill force-length and force-velocity curves (Fig. 3-10)."""
from __future__ import annotations

from pilotbdft.io.files import atomic_path
from pilotbdft.cli._common import command, out_file

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft curves`: parse, run the job, report."""
    from pilotbdft.plotting import muscle_curves
    out = out_file(args.out, "--out", (".png", ".svg", ".pdf"))
    with atomic_path(out) as tmp:
        muscle_curves(tmp)
    print(f"wrote {out}")
    return 0


def register(sub):
    """Add this command's parser."""
    c = command(sub, "curves", run, "Hill force-length and force-velocity curves (Fig. 3-10)")
    c.add_argument("--out", default="results/muscle_curves.png")
