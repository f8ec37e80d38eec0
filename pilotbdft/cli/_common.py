"""Shared pieces of the command line: loaders of the inputs, progress bars, the writing of
results and the one-line reports of failures. The checks of single options are in
`_checks` (re-exported here), those of whole inputs in `_inputs`."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pilotbdft.cli._checks import (RANGES, UserError, checked, checked_list, floats,
                                   out_file, out_folder)
from pilotbdft.cli._inputs import check_model
from pilotbdft.cli._progress import LineProgress

__all__ = ["UserError", "floats", "load_params", "freqs_of", "progress", "a0_for",
           "write_netcdf", "model_opt", "runner_and_a0", "DEFAULT_SETTINGS", "RANGES",
           "checked", "checked_list", "out_folder", "out_file", "solver_message",
           "report_failure", "report_interrupt", "interrupt_line", "muscles_opt", "muscles_of",
           "command", "wrote", "settings_of", "activations_of", "LineProgress",
           "refuse_repeats"]

# the chapter's (kp, alpha) pairs of Fig. 3-17: jobs.PILOT_SETTINGS, written out here so that
# building the parser imports no job (tests/test_cli.py holds the two equal)
DEFAULT_SETTINGS = [(0.5, 1.0), (1.25, 5.0)]


def load_params(args):
    """The pilot data of --model (default: the bundled pilot), with --with-deltoid applied."""
    from pilotbdft.pilot.params import PilotDataError, with_overrides
    model = getattr(args, "model", None)
    if model is not None and Path(model).is_dir():
        raise UserError(f"--model {model}: is a folder, expected a model file (.toml, .json or .osim)")
    try:
        from pilotbdft.io import load_model
        params = load_model(model)
        if getattr(args, "with_deltoid", False):
            params = with_overrides(params, {"muscles": {k: {"enabled": True}
                                                      for k in ("DELT1", "DELT2", "DELT3")}})
    except UnicodeDecodeError:
        raise UserError(f"--model {model}: not a UTF-8 text file") from None
    except (PilotDataError, FileNotFoundError, OSError, ValueError) as exc:
        text = str(exc)   # named once: "model file F: F: ..." reads as a stutter
        text = text[len(str(model)) + 2:] if model and text.startswith(f"{model}: ") else text
        raise UserError(f"model file {model or 'default'}: {text}") from exc
    check_model(params)   # posture and lengths within their sourced ranges
    return params


def freqs_of(args):
    """The --freqs option as an array of frequencies in Hz."""
    from pilotbdft.analysis.steady.marching import parse_freqs
    try:
        return refuse_repeats(parse_freqs(args.freqs))
    except ValueError as exc:
        raise UserError(f"--freqs: {exc}") from None


def refuse_repeats(freqs, option="--freqs"):
    """`freqs` (Hz), refused when a frequency appears twice as the sweep keys its units
    (`freq_key`: after parsing, so 1 and 1.0 are one, and so are 1 and 1 + 1e-12)."""
    from pilotbdft.analysis.steady.sweep import freq_key
    values, counts = np.unique([freq_key(f) for f in freqs], return_counts=True)
    if np.any(counts > 1):
        raise UserError(f"{option}: frequency {values[counts > 1][0]:g} Hz is given "
                        f"{counts[counts > 1][0]} times; give each frequency once")
    return freqs


def progress(total, desc, unit="freq"):
    """Progress on stderr: a tqdm bar on a terminal (or with PILOTBDFT_PROGRESS=1); plain
    lines otherwise (a log, a notebook, a pipe), see `LineProgress`; nothing with
    PILOTBDFT_PROGRESS=0.

    Parameters
    ----------
    total : int or None
        Units of work of the stage (None: unknown).
    desc : str
        The stage, as shown.
    unit : str
        What one unit is ("freq", "setting", ...).

    Returns
    -------
    tqdm.tqdm or LineProgress
        An object with ``update``, ``set_postfix``, ``close`` and ``with`` support.

    Examples
    --------
    >>> import os
    >>> os.environ["PILOTBDFT_PROGRESS"] = "0"
    >>> with progress(3, "demo") as bar:
    ...     bar.update(1)
    >>> del os.environ["PILOTBDFT_PROGRESS"]
    """
    import os
    from tqdm import tqdm
    mode = os.environ.get("PILOTBDFT_PROGRESS")
    if mode != "1" and not sys.stderr.isatty() and mode != "0":
        return LineProgress(total, desc, unit)
    return tqdm(total=total, desc=desc, unit=unit, leave=True, file=sys.stderr,
                disable=mode == "0", mininterval=0.5)


def settings_of(args, default=DEFAULT_SETTINGS, amplitude=1.0):
    """A Setting for every (kp, alpha) combination of --kp and --alpha (the `default`
    pairs when neither is given), with --kv and `amplitude`."""
    import itertools
    from pilotbdft.analysis.steady.sweep import Setting
    kv = checked(args.kv, "kv")
    pairs = list(default) if args.kp is None and args.alpha is None else itertools.product(
        checked_list(args.kp or "0.5", "kp"), checked_list(args.alpha or "1", "alpha"))
    return [Setting(kp, kv, alpha, amplitude) for kp, alpha in pairs]


def activations_of(args, default=None):
    """The a0 policy of --a0 (`default` when not given), --method and --cache."""
    from pilotbdft.jobs.activations import Activations
    cache = getattr(args, "cache", None)
    return Activations(a0=default if getattr(args, "a0", None) is None else args.a0,
                       method=getattr(args, "method", None) or "gradient",
                       cache=cache and out_folder(cache, "--cache"))


def a0_for(pm, args, kp, kv, alpha, out):
    """(a0, OptimResult or None) from --a0 (value, list, JSON/CSV file) or the optimiser,
    cached in the result store of --cache or OUT."""
    from pilotbdft.jobs._base import open_store
    from pilotbdft.jobs.activations import activations
    store = open_store(getattr(args, "cache", None) or out,
                       "--cache" if getattr(args, "cache", None) else "--out")
    return activations(pm, getattr(args, "a0", None), store, kp, kv, alpha,
                       getattr(args, "method", "gradient") or "gradient", progress)


def write_netcdf(results, path):
    """Write one or several BDFT datasets to a CF netCDF file (temporary name, renamed); a
    dataset whose variables lack units is written without the CF annotation, with a
    warning that names them."""
    import warnings
    from pilotbdft.io.netcdf import MissingUnitsError, combine_settings, write_netcdf as write
    from pilotbdft.io.files import atomic_path
    ds = results[0] if len(results) == 1 else combine_settings(results)
    try:
        write(ds, path)
    except MissingUnitsError as exc:
        warnings.warn(f"{path}: written without CF annotations ({exc})", RuntimeWarning,
                      stacklevel=2)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")


def runner_and_a0(args, out):
    """The pilot model, a sweep runner for it, and a0(kp, kv, alpha) by the --a0 policy."""
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model(load_params(args), muscles=muscles_of(args))
    runner = SweepRunner(pm, SweepOptions(tol=checked(getattr(args, "tol", 1e-3), "tol")))

    def a0_of(kp, kv, alpha):
        return a0_for(pm, args, kp, kv, alpha, out)[0] if pm.muscles else None
    return pm, runner, a0_of


def solver_message(exc, args) -> str:
    """One line for a solver failure, naming the likely cause."""
    causes = []
    kps = [float(v) for v in str(getattr(args, "kp", "") or "").split(",") if v.strip()]
    if kps and max(kps) > 5:
        causes.append(f"reflex gain kp = {max(kps):g} (the chapter's tasks use 0-1.25) makes "
                      "the reflex loop very stiff")
    try:
        params = load_params(args)
        joint, k = max(((n, float(np.max(j.stiffness))) for n, j in params.joints.items()),
                       key=lambda t: t[1])
        if k > 1e4:
            causes.append(f"{joint} stiffness {k:g} N m/rad makes the model too stiff to integrate")
    except Exception:
        pass
    cause = "; ".join(causes) or ("the model is unstable or too stiff at this setting; check "
                                  "the model data and lower kp, alpha or --amplitude")
    return f"solver failed in the {exc}; likely cause: {cause}"


def exports_of(path):
    """An --export path whose suffix a writer knows (io.writers), else one line."""
    from pilotbdft.io.writers import writer_for
    try:
        writer_for(path)
    except ValueError as exc:
        raise UserError(f"--export: {exc}") from None
    return Path(path)


def model_opt(sp):
    """The options every model-building command takes."""
    sp.add_argument("--model", metavar="FILE", help="pilot model: a pilot data file (.toml), a "
                    "pilot-model export (.json, see `model export`) or a MoBL-ARMS-style OpenSim "
                    "model (.osim); default: the bundled pilot")
    sp.add_argument("--with-deltoid", action="store_true", help="add the 3 deltoid bundles")


def _lead():
    import os
    return "\n" if sys.stderr.isatty() or os.environ.get("PILOTBDFT_PROGRESS") == "1" else ""


def one_line(text) -> str:
    """`text` as one line: the line breaks of an echoed value (newline, form feed, U+2028,
    ...) written as escapes."""
    text = str(text)
    if len(text.splitlines()) <= 1 and not text.endswith(("\n", "\r")):
        return text
    return "".join(repr(ch)[1:-1] if ch.splitlines() != [ch] or ch in "\n\r" else ch
                   for ch in text)


def _say(line):
    print(f"{_lead()}pilotbdft: {one_line(line)}", file=sys.stderr)   # below a progress bar


def interrupt_line(store, kept=None, what="unit") -> str:
    """The line that reports Ctrl-C: what was kept and how to continue.

    Parameters
    ----------
    store : Path or None
        Where the finished work is kept (None: the command has no output folder).
    kept : bool, optional
        Whether anything is kept there (default: whether `store` exists).
    what : str
        What one finished piece of work is ("unit", "pilot").

    Returns
    -------
    str
        The line, without the ``pilotbdft:`` lead.

    Examples
    --------
    >>> interrupt_line(Path("/nonexistent/population.zarr"), what="pilot")
    'interrupted; nothing was written'
    """
    if store is not None and (store.exists() if kept is None else kept):
        return (f"interrupted; every finished {what} is kept in {store}; rerun the same "
                "command to continue")
    return "interrupted; nothing was written"


def _store_of(args):
    """The result store of the command's --out, or None without one."""
    from pilotbdft.io.store import STORE_NAME
    out = getattr(args, "out", None)
    return Path(out) / STORE_NAME if out else None


def watchdog_line(args) -> str:
    """The same line, for the watchdog that ends a process stuck in a long C++ call."""
    return f"{_lead()}pilotbdft: {interrupt_line(_store_of(args), kept=True)}"


def report_interrupt(args) -> int:
    """One line after Ctrl-C: what was kept and how to continue."""
    _say(interrupt_line(_store_of(args)))
    return 130


def report_failure(exc, args) -> int:
    """One line for any failure: user errors and solver failures exit 2; anything else is
    an internal error, whose full trace is saved to a file that the line names (exit 1)."""
    import tempfile
    import time
    import traceback
    from pilotbdft.analysis.steady.marching import SolverError
    from pilotbdft.io.store import StoreError
    from pilotbdft.jobs._base import JobError
    from pilotbdft.analysis import interrupt
    from pilotbdft.pilot.params import PilotDataError
    if interrupt.requested():   # Ctrl-C surfaced as some library's error
        return report_interrupt(args)
    if isinstance(exc, SolverError):
        _say("error: " + solver_message(exc, args))
        return 2
    if isinstance(exc, (UserError, JobError, StoreError, PilotDataError)):
        _say(f"error: {exc}")
        return 2
    if isinstance(exc, MemoryError):
        _say("error: out of memory; ask for less work (fewer frequencies, a shorter duration)")
        return 2
    path = Path(tempfile.gettempdir()) / f"pilotbdft-crash-{time.strftime('%Y%m%d-%H%M%S')}.txt"
    try:
        path.write_text("".join(traceback.format_exception(exc)))
        where = f"full trace in {path}"
    except OSError:
        where = "the trace could not be saved"
    _say(f"internal error: {type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''} "
         f"({where}; please report it)")
    return 1


def sweep_opts(sp, kp=None, alpha=None, freqs="0.8:8:20", out="results"):
    """The options of a BDFT sweep, one spelling and type everywhere: --kp and --alpha
    (comma lists; a grid of settings), --kv, --freqs, --amplitude, --tol, --a0, --cache,
    --out. `kp`/`alpha` None: the command chooses its default settings."""
    both = "; ".join(f"kp={a:g}, alpha={b:g}" for a, b in DEFAULT_SETTINGS)
    sp.add_argument("--kp", default=kp, help="reflex gain(s), e.g. 0.5 or 0,0.5,1.25" +
                    ("" if kp is not None else f" (default: the chapter's two settings, {both}; "
                                               "with --alpha alone: 0.5)"))
    sp.add_argument("--alpha", default=alpha, help="shoulder/wrist stiffness-damping factor(s)" +
                    ("" if alpha is not None else " (default: with --kp alone, 1; with neither, "
                                                  "the chapter's two settings, see --kp)"))
    sp.add_argument("--kv", default="0", help="reflex gain on lengthening speed")
    sp.add_argument("--freqs", default=freqs, help="start:stop:count (log-spaced) or a comma list, Hz")
    sp.add_argument("--amplitude", default="1", help="acceleration amplitude, m/s^2")
    sp.add_argument("--tol", default="1e-3", help="steady-state tolerance (relative)")
    sp.add_argument("--a0", help="activations: one value, a comma list, or a JSON/CSV file "
                                 "(skips optimisation)")
    sp.add_argument("--cache", help="folder whose result store holds optimised activations (default OUT)")
    sp.add_argument("--out", default=out, help="output folder (its results.sqlite holds finished units)")


def muscles_opt(sp):
    """--no-muscles: the passive system (bones, joints, stick; no muscle at all)."""
    sp.add_argument("--no-muscles", action="store_true",
                    help="the passive system: arm and stick without muscles (no a0, kp, kv)")


def muscles_of(args) -> bool:
    """Whether the model is built with its muscles (not --no-muscles)."""
    return not getattr(args, "no_muscles", False)


def command(sub, name, run, help, *options, **parser_kw):
    """Add the parser of command `name` (running `run`) with the shared `options` (functions
    that add arguments to a parser, e.g. model_opt); returns it for command-specific ones."""
    parser = sub.add_parser(name, help=help, **parser_kw)
    for add in options:
        add(parser)
    parser.set_defaults(fn=run)
    return parser


def wrote(folder, names, note="") -> int:
    """The closing line of a command that wrote `names` into `folder`; exit code 0."""
    names = list(names)
    listed = ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else "".join(names)
    print(f"wrote {listed} in {folder}/" + (f" {note}" if note else ""))
    return 0
