"""Compile the main job's native code ahead of time (once per machine and model)."""
from __future__ import annotations

from pilotbdft.cli._common import command, load_params, model_opt, muscles_of, muscles_opt

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft compile`: parse, run the job, report."""
    from pilotbdft.analysis.native import cache_dir
    from pilotbdft.jobs.compile import compile_native
    libs = compile_native(load_params(args), muscles=muscles_of(args), bare=not args.no_bare,
                          method=args.method)
    if not libs:
        print("no native code: no C compiler found (CC, gcc, cc) or PILOTBDFT_NATIVE=0")
        return 0
    print(f"{len(libs)} native libraries in {cache_dir()}: "
          + ", ".join(p.name for p in libs))
    return 0


def register(sub):
    """Add this command's parser."""
    c = command(sub, "compile", run, "compile the main job's native code into the cache "
                "(PILOTBDFT_CACHE_DIR, else ~/.cache/pilotbdft): later runs are faster",
                model_opt, muscles_opt)
    c.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"],
                   help="the activation optimiser the runs will use (gradient: its adjoint library)")
    c.add_argument("--no-bare", action="store_true", help="skip the bare stick's functions")
