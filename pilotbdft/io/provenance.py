"""What every result file says about the run that wrote it: the CF ``history`` line (UTC
date, the command, the pilotbdft version), the job's inputs hash and, for a model imported
from OpenSim, the import report.

A job entry point is wrapped once by `recorded`; while it runs, every writer (netCDF and
Zarr through `io.netcdf.cf_ready`, JSON through `io.files.write_json` and the ``.json``
writer) takes these attributes from `run_attrs`, so no job passes them itself. The job's
inputs hash is the SHA-256 (`io.store.inputs_hash`) of its arguments in a canonical form
(`call_inputs`): data files by their bytes, a pilot by its values, option objects by their
fields, functions by their qualified names; where the results go (output folder, cache,
progress, logging: `WHERE_NOT_WHAT`) does not enter it.
``job.inputs_hash(*args, **kwargs)`` gives the hash a call would record.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import inspect
import os
from pathlib import Path

import numpy as np

__all__ = ["record_command", "recorded", "run_attrs", "provenance", "call_inputs",
           "current_record", "portable_path", "WHERE_NOT_WHAT", "CONVENTIONS"]

CONVENTIONS = "CF-1.8"   # the metadata conventions every netCDF file of pilotbdft follows
# arguments that say where results go or how the run is shown, not what is computed
WHERE_NOT_WHAT = frozenset({"out", "outputs", "folder", "progress", "log", "on_result",
                            "execution", "store", "workers", "cache"})
_STATE = {"command": None, "stack": [], "last": None}


def record_command(argv) -> None:
    """Remember the command line that is running (the CLI calls this), for the ``history``
    of every file; the record of the job it runs then stays in force for the files the
    command writes after the job returns.

    Parameters
    ----------
    argv : sequence of str
        The command and its arguments (``["pilotbdft", "bdft", "--out", "x"]``).

    Returns
    -------
    None

    Examples
    --------
    >>> record_command(["pilotbdft", "bdft", "--out", "results"])
    >>> run_attrs()["history"].endswith("pilotbdft bdft --out results (pilotbdft " + __import__("pilotbdft").__version__ + ")")
    True
    >>> record_command(None)   # back to library use
    """
    _STATE["command"] = None if argv is None else [_portable_arg(str(a)) for a in argv]
    _STATE["last"] = None


def _portable_arg(arg: str) -> str:
    """A command-line argument without the machine's folders (``--out=/tmp/x`` too)."""
    key, eq, value = arg.partition("=") if arg.startswith("--") else ("", "", arg)
    if os.path.isabs(value):
        value = portable_path(value)
    return f"{key}{eq}{value}"


def current_record() -> dict | None:
    """The record of the job running now (``job``, ``inputs_sha256``, ``opensim_import``),
    or None outside a job.

    Returns
    -------
    dict or None
        The record.

    Examples
    --------
    >>> current_record() is None
    True
    """
    if _STATE["stack"]:
        return _STATE["stack"][-1]
    return _STATE["last"] if _STATE["command"] is not None else None


def run_attrs() -> dict:
    """The attributes every result file gets: ``history`` (always), ``inputs_sha256`` and
    ``opensim_import`` (inside a `recorded` job; the latter for an imported model).

    Returns
    -------
    dict
        The attributes (text values).

    Examples
    --------
    >>> sorted(run_attrs())
    ['history']
    """
    from pilotbdft import __version__
    record = current_record()
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    command = (" ".join(_STATE["command"]) if _STATE["command"] is not None
               else f"pilotbdft.jobs.{record['job']}" if record else "pilotbdft")
    attrs = {"history": f"{now}: {command} (pilotbdft {__version__})"}
    if record:
        attrs["inputs_sha256"] = record["inputs_sha256"]
        if record["opensim_import"]:
            attrs["opensim_import"] = "\n".join(record["opensim_import"])
    return attrs


def provenance(inputs=None, **extra) -> dict:
    """Global attributes: Conventions, package version, creation date, `run_attrs` (the
    CF ``history``, the job's inputs hash) and, outside a job, the SHA-256 of ``inputs``.

    Parameters
    ----------
    inputs : object, optional
        What the results were computed from; outside a `recorded` job its SHA-256
        (`io.store.inputs_hash`) becomes ``inputs_sha256`` (inside one, the job's is used).
    **extra
        Further attributes (None values are left out).

    Returns
    -------
    dict
        The global attributes.

    Examples
    --------
    >>> sorted(provenance(inputs={"kp": 0.5}))[:4]
    ['Conventions', 'date_created', 'history', 'inputs_sha256']
    """
    from pilotbdft import __version__
    run = run_attrs()
    attrs = {"Conventions": CONVENTIONS, "source": f"pilotbdft {__version__}",
             "pilotbdft_version": __version__, "date_created": run["history"].split(": ")[0]}
    if inputs is not None and "inputs_sha256" not in run:
        from pilotbdft.io.store import inputs_hash
        attrs["inputs_sha256"] = inputs_hash(inputs=inputs)
    attrs.update(run)
    attrs.update({k: v for k, v in extra.items() if v is not None})
    return attrs


# ------------------------------------------------------------------ the job's inputs
def _pilot_params():
    from pilotbdft.pilot.params import PilotParams
    return PilotParams


def _canon(value, reports, depth=0):
    """`value` in a form `inputs_hash` takes: the same for the same content."""
    if depth > 12:
        return type(value).__qualname__
    deeper = functools.partial(_canon, reports=reports, depth=depth + 1)
    if value is None or isinstance(value, (bool, int, float, np.number, np.bool_, np.ndarray)):
        return value
    if isinstance(value, (str, Path)):
        return _canon_path(value, reports)
    if isinstance(value, _pilot_params()):
        meta = (value.data or {}).get("meta") or {}
        summary = (meta.get("opensim_import") or {}).get("summary")
        if summary and summary not in reports:
            reports.append(summary)
        return {"pilot": deeper({k: v for k, v in value.to_dict().items() if k != "path"})}
    if isinstance(value, dict):
        return {str(k): deeper(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        items = [deeper(v) for v in value]
        return sorted(items, key=repr) if isinstance(value, (set, frozenset)) else items
    if callable(value) and not dataclasses.is_dataclass(value):   # a law, a function
        return {"callable": f"{getattr(value, '__module__', '')}."
                            f"{getattr(value, '__qualname__', type(value).__qualname__)}"}
    if hasattr(value, "data_vars") and hasattr(value, "attrs"):   # an xarray Dataset
        return {"variables": {str(k): v.values for k, v in value.variables.items()},
                "attrs": deeper(dict(value.attrs))}
    if dataclasses.is_dataclass(value):
        return {"type": type(value).__qualname__,
                **{f.name: deeper(getattr(value, f.name)) for f in dataclasses.fields(value)
                   if f.name not in WHERE_NOT_WHAT}}
    if hasattr(value, "__dict__"):
        return {"type": type(value).__qualname__, **{k: deeper(v) for k, v in vars(value).items()
                                                     if not k.startswith("_")}}
    return type(value).__qualname__


def _canon_path(value, reports):
    """A data file by its bytes; a folder (where things go) not at all; any other string as
    it is."""
    from pilotbdft.io.store import file_digest
    text = str(value)
    if len(text) > 4096 or "\n" in text or not text:
        return text
    path = Path(text)
    try:
        if path.is_file():
            if path.suffix.lower() == ".osim":
                from pilotbdft.io.opensim import opensim_data
                summary = opensim_data(path)["meta"]["opensim_import"]["summary"]
                if summary not in reports:
                    reports.append(summary)
            return {"file_sha256": file_digest(path)}
        if path.is_dir():
            return None
    except (OSError, ValueError):
        # a string that only looks like a path (a name too long, a file it cannot read or
        # parse) counts as its text; the job itself reports a file it cannot use
        pass
    return text


def call_inputs(fn, args, kwargs) -> tuple[dict, list]:
    """The canonical inputs of the call ``fn(*args, **kwargs)`` (every argument, defaults
    included, but those in `WHERE_NOT_WHAT`) and the OpenSim import reports of the models
    among them.

    Parameters
    ----------
    fn : callable
        The job function (unwrapped or `recorded`).
    args, kwargs : tuple, dict
        The call's arguments.

    Returns
    -------
    (dict, list of str)
        Argument name -> canonical value; the import reports.

    Examples
    --------
    >>> def job(out, freqs, *, kp=0.5, progress=None):
    ...     pass
    >>> call_inputs(job, ("results", [1.0, 2.0]), {})[0]
    {'freqs': [1.0, 2.0], 'kp': 0.5}
    """
    bound = inspect.signature(inspect.unwrap(fn)).bind(*args, **kwargs)
    bound.apply_defaults()
    reports: list = []
    values = {}
    for name, value in bound.arguments.items():
        if name in WHERE_NOT_WHAT:
            continue
        param = bound.signature.parameters[name]
        if param.kind is param.VAR_KEYWORD:
            values.update({k: _canon(v, reports) for k, v in value.items() if k not in WHERE_NOT_WHAT})
        else:
            values[name] = _canon(value, reports)
    return values, reports


def recorded(job: str):
    """Decorator of a job entry point: while it runs, every result file records the job's
    inputs hash (and the import report of an OpenSim model among its inputs).

    Parameters
    ----------
    job : str
        The job's name (its function; the ``history`` of a library call names it).

    Returns
    -------
    callable
        The decorator; the wrapped function has ``inputs_hash(*args, **kwargs)``.

    Examples
    --------
    >>> @recorded("demo")
    ... def demo(out, freqs):
    ...     return run_attrs()["inputs_sha256"]
    >>> demo("a", [1.0]) == demo("b", [1.0]) == demo.inputs_hash("c", [1.0])
    True
    >>> demo("a", [1.0]) == demo("a", [2.0])
    False
    """
    def wrap(fn):
        def inputs_hash(*args, **kwargs):
            from pilotbdft.io.store import inputs_hash as sha
            return sha(job=job, inputs=call_inputs(fn, args, kwargs)[0])

        @functools.wraps(fn)
        def run(*args, **kwargs):
            from pilotbdft.io.store import inputs_hash as sha
            values, reports = call_inputs(fn, args, kwargs)
            record = {"job": job, "inputs_sha256": sha(job=job, inputs=values),
                      "opensim_import": reports}
            _STATE["stack"].append(record)
            try:
                return fn(*args, **kwargs)
            finally:
                _STATE["stack"].remove(record)
                if not _STATE["stack"]:
                    _STATE["last"] = record
        run.inputs_hash = inputs_hash
        return run
    return wrap


def portable_path(path) -> str:
    """`path` without the machine's folders: a file shipped with the package as
    ``pilotbdft/...``, a file under the working folder relative to it, any other by its
    name only (exports hold no absolute path).

    Parameters
    ----------
    path : path-like or None
        A file the results were computed from.

    Returns
    -------
    str or None
        The portable spelling (None stays None).

    Examples
    --------
    >>> import pilotbdft, pathlib
    >>> portable_path(pathlib.Path(pilotbdft.__file__).parent / "vehicle" / "x.toml")
    'pilotbdft/vehicle/x.toml'
    >>> portable_path("/somewhere/else/vehicle.toml")
    'vehicle.toml'
    """
    if path is None:
        return None
    path = Path(path)
    if not path.is_absolute():
        return path.as_posix()
    package = Path(__file__).resolve().parents[1]
    for root, prefix in ((package, "pilotbdft"), (Path.cwd().resolve(), ".")):
        try:
            return (Path(prefix) / path.resolve().relative_to(root)).as_posix()
        except ValueError:
            continue
    return path.name
