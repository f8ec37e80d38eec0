"""pilotbdft command line. Thin: each command parses, calls the library, writes, reports.

Every command is one module of this package with `register(subparsers)`; adding a command
is a new module plus one name in COMMANDS. Every user error ends as one clear line on
stderr and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ._common import UserError

__all__ = ["COMMANDS", "build_parser", "main", "UserError"]

COMMANDS = ("bdft", "study", "reproduce", "fit", "population", "optimize", "simulate",
            "model", "muscles", "graph", "curves")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with one subcommand per module in COMMANDS."""
    p = argparse.ArgumentParser(
        prog="pilotbdft",
        description="Predict the biodynamic feedthrough (BDFT) of a helicopter pilot's right arm "
                    "on the cyclic stick from a multibond-graph neuromusculoskeletal model. "
                    "Start with `pilotbdft bdft --out results`.")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 done, 2 user error or solver
    failure, 130 interrupted, 1 internal error with the trace saved to a file)."""
    from ..analysis import interrupt
    from ._common import report_failure, report_interrupt
    args = build_parser().parse_args(argv)
    try:
        with interrupt.handling():
            return args.fn(args)
    except KeyboardInterrupt:
        return report_interrupt(args)
    except BrokenPipeError:  # output piped into `head` and closed: not an error of ours
        sys.stderr.close()
        return 0
    except Exception as exc:
        return report_failure(exc, args)


if __name__ == "__main__":
    sys.exit(main())
