"""Files that appear whole or not at all: a temporary sibling renamed onto the target."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "atomic_text", "json_ready", "write_json", "portable_path"]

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


def write_json(path, obj):
    """Write `obj` atomically as strict JSON (`json_ready`), indented.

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
    atomic_text(path, json.dumps(json_ready(obj), indent=2, allow_nan=False))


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
