"""pilotbdft command line. Thin: each command parses, calls the library, writes, reports.

Every command is one module of this package with `register(subparsers)`; adding a command
is a new module plus one name in COMMANDS. Every user error ends as one clear line on
stderr and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

__all__ = ["COMMANDS", "build_parser", "main", "UserError", "OPTION_HELP", "quick_exit"]

COMMANDS = ("bdft", "study", "reproduce", "claims", "fit", "population", "optimize", "simulate",
            "model", "muscles", "graph", "curves", "linearize", "rpc", "sensitivity", "compile",
            "cache", "tasks")


def __getattr__(name):
    # UserError lives in _common, which loads numpy: not on `import pilotbdft.cli`, so that
    # main() can set the BLAS threads before numpy starts OpenBLAS
    if name == "UserError":
        from pilotbdft.cli._common import UserError
        return UserError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# help for the options shared by several commands, where a command gives none
OPTION_HELP = {
    "kp": "reflex gain(s) on muscle stretch, eq. (57) [-]; a comma list where accepted",
    "kv": "reflex gain on muscle lengthening speed, eq. (57) [-]",
    "alpha": "task factor(s) on the stiffness and damping of the alpha joints [-]",
    "amplitude": "lateral airframe acceleration amplitude [m/s^2]",
    "freqs": "excitation frequencies [Hz]: start:stop:count (log-spaced) or a comma list",
    "out": "output directory (created if missing)",
    "method": "activation optimiser: gradient (exact adjoint gradients) or nelder-mead",
    "duration": "simulated time [s]",
    "bare": "the bare stick, without the arm",
    "no_gravity": "switch gravity off",
    "format": "output file format",
    "seed": "random seed of the sampled pilots",
    "kp_min": "lower bound of kp in the search [-]", "kp_max": "upper bound of kp [-]",
    "alpha_min": "lower bound of alpha in the search [-]", "alpha_max": "upper bound of alpha [-]",
}

EPILOG = """examples:
  pilotbdft bdft --out results                      the main job: BDFT of the chapter's two settings
  pilotbdft bdft --kp 0,0.5 --alpha 1 --a0 0.05     fixed activations, no optimisation
  pilotbdft bdft --no-muscles --kp 0                the passive arm on the stick
  pilotbdft model export --out pilot.json           the model as versioned JSON (schema 1)
  pilotbdft muscles --model MOBL_ARMS_41.osim       muscles of an imported OpenSim model
  pilotbdft simulate --accel-amplitude 1 --accel-freq 2 --out sim
  pilotbdft compile                                 native code for later runs, once per machine
  pilotbdft <command> --help                        options of a command, with their defaults"""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows defaults (but not empty ones, nor a second time where the help text states
    its default) and keeps the examples' line breaks."""

    def _get_help_string(self, action):
        if (action.default is None or action.default is False or action.default == argparse.SUPPRESS
                or "default" in (action.help or "").lower()):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Every (sub)parser shows defaults and fills shared options' help from OPTION_HELP."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        """A mistyped command line: one line on stderr (not the whole usage), exit 2."""
        from pilotbdft.cli._common import one_line
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see: {self.prog} --help)\n")

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        if action.help is None and action.dest in OPTION_HELP:
            action.help = OPTION_HELP[action.dest]
        return action


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with one subcommand per module in COMMANDS."""
    from pilotbdft import __version__
    p = _Parser(
        prog="pilotbdft", epilog=EPILOG,
        description="Predict the biodynamic feedthrough (BDFT) of a helicopter pilot's right arm "
                    "on the cyclic stick from a multibond-graph neuromusculoskeletal model. "
                    "Start with `pilotbdft bdft --out results`.")
    p.add_argument("--version", action="version", version=f"pilotbdft {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return p


@contextlib.contextmanager
def _one_blas_thread():
    """OPENBLAS_NUM_THREADS=1 (unless the user set it) for this command and the processes
    it starts, as it was afterwards. The jobs run threads of their own (settings optimised
    in parallel, a sweep beside them, CasADi maps): OpenBLAS threads on top of those
    oversubscribe the cores and spin (the main job used 3x the CPU), and results differ
    at ~1e-13 with the thread count, so a resumed run needs the same count. OpenBLAS reads
    it when numpy loads: in a fresh `pilotbdft` process that is after this point."""
    had = "OPENBLAS_NUM_THREADS" in os.environ
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        yield
    finally:
        if not had:
            os.environ.pop("OPENBLAS_NUM_THREADS", None)


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 done, 2 user error or solver
    failure, 130 interrupted, 1 internal error with the trace saved to a file). From the
    command line (``argv`` None) a command that asked for `quick_exit` ends the process
    here (`_end_now`)."""
    with _one_blas_thread():
        code = _main(argv)
    if argv is None and _QUICK_EXIT:
        _end_now(code)
    return code


def _end_now(code: int) -> None:
    """End the process with `code` after the exit handlers, without the interpreter's
    teardown (~0.2 s after a bdft run: freeing every module and model object one by one,
    which the operating system does at once). Only with no other non-daemon thread alive
    (else the usual exit joins it); the handlers run as at any exit (`quick_exit`'s
    collection, which closes the result store and merges its log; temporary folders;
    child processes; logging), the standard streams are flushed."""
    import threading
    main_thread = threading.main_thread()
    if any(t is not main_thread and not t.daemon for t in threading.enumerate()):
        return
    import atexit
    _flush()
    atexit._run_exitfuncs()
    _flush()
    os._exit(code)


def _flush():
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass   # closed (a pipe read by `head`), or no stream


def _main(argv):
    from pilotbdft.analysis import interrupt
    from pilotbdft.cli._common import LineProgress, report_failure, report_interrupt, watchdog_line
    from pilotbdft.io.netcdf import record_command
    args = build_parser().parse_args(argv)
    record_command(["pilotbdft", *(sys.argv[1:] if argv is None else argv)])
    LineProgress.start_run()   # plain progress lines: the first one interval from now
    created = _missing_folders(getattr(args, "out", None))
    code = 1
    try:
        with interrupt.handling(watchdog_line(args)):
            from pilotbdft.cli._inputs import check_inputs
            check_inputs(args)   # output path, input files, exclusive options: before any work
            code = args.fn(args)
            return code
    except KeyboardInterrupt:
        code = report_interrupt(args)
        return code
    except BrokenPipeError:  # output piped into `head` and closed: not an error of ours
        sys.stderr.close()
        code = 0
        return code
    except Exception as exc:
        code = report_failure(exc, args)
        return code
    finally:
        record_command(None)   # the command's history ends with it (main() may be called again)
        if code:
            _remove_empty(created)


_QUICK_EXIT = []


def quick_exit() -> None:
    """End this process without the interpreter's collections over what is still alive.

    At exit (registered once, run before the other exit handlers): one collection of what
    is unreachable then (a job's result store, files and figures are finalized as usual:
    the store's connection closes and its write-ahead log is merged), then everything still
    alive is frozen (`gc.freeze`), so the interpreter's teardown frees it by reference
    count only instead of collecting it generation by generation. After a bdft run those
    collections took 0.4-1.5 s, more than the sweep; the collection here ~0.12 s
    (benchmarks/cold_process.py, "start and exit"). Call it when a command is done. From
    the command line `main` then ends the process after the exit handlers, without the
    interpreter's teardown (`_end_now`).

    Returns
    -------
    None

    Examples
    --------
    >>> quick_exit(); quick_exit()   # the second call registers nothing more
    >>> len(_QUICK_EXIT)
    1
    """
    if _QUICK_EXIT:
        return
    import atexit
    import gc

    def collect_then_freeze():
        gc.collect()
        gc.freeze()
    atexit.register(collect_then_freeze)
    _QUICK_EXIT.append(collect_then_freeze)


def _missing_folders(out) -> list:
    """The folders of `out` (and its parents) that do not exist yet, deepest first."""
    import os
    if not isinstance(out, (str, os.PathLike)):
        return []
    from pathlib import Path
    path, missing = Path(out).absolute(), []
    while not path.exists() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


def _remove_empty(folders) -> None:
    """Remove the folders a refused or failed run created and left empty (deepest first)."""
    for folder in folders:
        try:
            folder.rmdir()   # only if empty: a store with finished units is kept
        except OSError:
            return


if __name__ == "__main__":
    sys.exit(main())
