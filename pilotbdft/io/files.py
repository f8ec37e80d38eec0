"""Files that appear whole or not at all: a temporary sibling renamed onto the target."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "atomic_text", "json_ready", "muscle_keyed", "write_json",
           "InputFileError", "read_text", "read_document"]

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary name next to `path` (same suffix, so writers chosen by suffix
    work); on success it is renamed to `path`, on any error or interrupt it is removed:
    readers see the old file or the new, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.",
                               suffix=f".part{path.suffix}")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)   # mkstemp makes 0600; exports are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_text(path, text: str):
    """Write text to path atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def json_ready(obj):
    """`obj` with NumPy scalars and arrays made plain and non-finite floats made None, so
    that it serialises as strict JSON (no NaN, no Infinity).

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, numbers, arrays and strings.

    Returns
    -------
    object
        The same structure in plain Python types.

    Examples
    --------
    >>> json_ready({"a": float("nan"), "b": np.arange(2)})
    {'a': None, 'b': [0, 1]}
    """
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [json_ready(v) for v in (obj.tolist() if isinstance(obj, np.ndarray) else obj)]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def muscle_keyed(doc, labels, keys=("a0",)):
    """`doc` with every list of one value per muscle under one of `keys` keyed by muscle
    label (JSON results key their per-muscle vectors by name).

    Parameters
    ----------
    doc : object
        Nested dicts and lists (`json_ready` form).
    labels : sequence of str
        The muscle labels, in the order of the vectors.
    keys : sequence of str
        The keys whose lists are per-muscle vectors.

    Returns
    -------
    object
        A copy with those lists as ``{label: value}``.

    Examples
    --------
    >>> muscle_keyed({"x": [{"a0": [0.1, 0.2]}], "b": [1, 2]}, ["BIC", "PT"])
    {'x': [{'a0': {'BIC': 0.1, 'PT': 0.2}}], 'b': [1, 2]}
    """
    if isinstance(doc, dict):
        return {k: dict(zip(labels, v)) if k in keys and isinstance(v, list)
                and len(v) == len(labels) else muscle_keyed(v, labels, keys)
                for k, v in doc.items()}
    if isinstance(doc, list):
        return [muscle_keyed(v, labels, keys) for v in doc]
    return doc


def write_json(path, obj):
    """Write `obj` atomically as strict JSON (`json_ready`), indented; its ``units``
    spelled as UDUNITS does (`io.units.udunits_map`). Inside a job (`io.provenance.recorded`)
    a document that is a table also gets the run's ``history``, ``inputs_sha256`` and, for
    an imported OpenSim model, ``opensim_import`` (`io.provenance.run_attrs`).

    Parameters
    ----------
    path : path-like
        Target file.
    obj : object
        What to write.

    Returns
    -------
    None

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "a.json"
    >>> write_json(target, {"x": float("inf")})
    >>> import json
    >>> json.loads(target.read_text())
    {'x': None}
    """
    import json
    from pilotbdft.io.provenance import current_record, run_attrs
    from pilotbdft.io.units import udunits_map
    obj = udunits_map(json_ready(obj))
    if isinstance(obj, dict) and current_record() is not None:
        obj = {**obj, **run_attrs()}
    atomic_text(path, json.dumps(obj, indent=2, allow_nan=False))


class InputFileError(ValueError):
    """An input file that cannot be used (missing, a folder, binary, not UTF-8, not valid
    JSON/TOML, or of the wrong shape): the message is one line that names the file.
    ``where`` names the file (with the option), ``problem`` says what is wrong."""

    def __init__(self, where: str, problem: str):
        self.where, self.problem = where, problem
        super().__init__(f"{where}: {problem}")


def read_text(path, what="input file", suffixes=None) -> str:
    """The text of an input file, refused in one line when it is missing, a folder, of an
    unknown kind, binary or not UTF-8: the one reader of every command's input files.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        How the message names it (the option, e.g. ``"--vehicle"``).
    suffixes : sequence of str, optional
        The accepted suffixes (lower case, with the dot); None accepts any.

    Returns
    -------
    str
        The decoded text.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "junk.toml"
    >>> _ = f.write_bytes(bytes([0xf1, 0x00, 0x80]))
    >>> try:
    ...     read_text(f, "--vehicle")
    ... except InputFileError as exc:
    ...     print(str(exc).split(": ", 1)[1])
    not a UTF-8 text file (binary bytes)
    """
    path = Path(path)
    where = f"{what} {path}"
    if path.is_dir():
        raise InputFileError(where, "is a folder, expected a file")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise InputFileError(where, f"unknown file type {path.suffix or '(no suffix)'!r}; "
                             f"expected {', '.join(suffixes)}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(where, "no such file") from None
    except OSError as exc:
        raise InputFileError(where, f"cannot read ({exc.strerror or exc})") from None
    if b"\x00" in data:
        raise InputFileError(where, "not a UTF-8 text file (binary bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(where, f"not a UTF-8 text file (byte {exc.start} is not "
                             "UTF-8)") from None


def read_document(path, what="input file", keys=(), suffixes=(".json", ".toml")) -> dict:
    """A JSON or TOML input file (by suffix) as a table: `read_text`, then parsed, then
    checked to be a table (not ``[]``, ``null`` or a number) holding `keys`.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        How the message names it (the option, e.g. ``"--model"``).
    keys : sequence of str
        Top-level keys the document must have.
    suffixes : sequence of str
        The accepted suffixes (``.json`` is parsed as JSON, any other as TOML).

    Returns
    -------
    dict
        The parsed document.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "model.json"
    >>> _ = f.write_text("[]")
    >>> try:
    ...     read_document(f, "--model")
    ... except InputFileError as exc:
    ...     print(str(exc).split(": ", 1)[1])
    expected a JSON object (a table of keys), got a list
    >>> _ = f.write_text('{"input": {}}')
    >>> sorted(read_document(f, "--model", keys=("input",)))
    ['input']
    """
    import json
    import tomllib
    path = Path(path)
    text = read_text(path, what, suffixes)
    kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
    try:
        doc = json.loads(text) if kind == "JSON" else tomllib.loads(text)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError, TOMLDecodeError
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputFileError(f"{what} {path}", f"not valid {kind} ({first})") from None
    if not isinstance(doc, dict):
        name = "null" if doc is None else type(doc).__name__
        raise InputFileError(f"{what} {path}", f"expected a {kind} "
                             f"{'object' if kind == 'JSON' else 'table'} (a table of keys), "
                             f"got a {name}")
    missing = [k for k in keys if k not in doc]
    if missing:
        raise InputFileError(f"{what} {path}", f"missing key(s) {', '.join(map(repr, missing))}")
    return doc
