"""The model's bond graph as DOT, SVG or PNG."""
from __future__ import annotations


from pilotbdft.cli._common import command, UserError, load_params, model_opt, muscles_opt, muscles_of, out_file


def run(args):
    """`pilotbdft graph`: parse, run the job, report."""
    from pilotbdft.bondgraph import BondGraphError
    from pilotbdft.bondgraph.draw import render, to_dot
    from pilotbdft.pilot.assembly import build_pilot_model
    if args.out:
        out_file(args.out, "--out", (".dot", ".gv", ".svg", ".png", ".pdf", ""))
    pm = build_pilot_model(load_params(args), with_pilot=not args.bare, muscles=muscles_of(args))
    pm.equations()  # assigns causality so the strokes are drawn
    if not args.out:
        print(to_dot(pm.model))
        return 0
    try:
        paths = render(pm.model, args.out)
    except BondGraphError as exc:
        raise UserError(str(exc)) from None
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(sub):
    """Add this command's parser."""
    g = command(sub, "graph", run, "the model's bond graph as DOT/SVG/PNG", model_opt, muscles_opt)
    g.add_argument("--bare", action="store_true", help="the bare stick only")
    g.add_argument("--out", help="file (.dot/.svg/.png); default: DOT on stdout")
