"""The documented cache: everything pilotbdft keeps outside an output folder.

It lives below one root (`$PILOTBDFT_CACHE_DIR`, else `$XDG_CACHE_HOME/pilotbdft`, else
``~/.cache/pilotbdft``), one folder per kind (`FOLDERS`). Every entry is named by a hash of
what determines it, so clearing a folder costs the next run only the time to derive its
entries again (`pilotbdft cache`, `jobs.cache`). A module keeps things only in a folder of
`FOLDERS` (`cache_folder` refuses any other), so the list of what the cache holds is whole.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["FOLDERS", "cache_root", "cache_folder"]

# folder -> what it holds (and which module keeps it)
FOLDERS = {
    "native": "compiled C libraries of the model's functions (analysis.native); "
              "`pilotbdft compile` builds them ahead of time",
    "code": "import lists behind the code hashes in the cache's and store's keys (_code)",
    "operating": "operating points of sweeps from the reference pose (analysis.operating, "
                 "through io.kept)",
    "steady": "harmonic balance's set-up at a point: A, B and the invariant leaf "
              "(analysis.steady, through io.kept)",
    "activations": "optimised a0 of runs without an output folder (jobs.linearize)",
}


def cache_root() -> Path:
    """The root of the cache (created by the first module that keeps something in it).

    Returns
    -------
    pathlib.Path
        `$PILOTBDFT_CACHE_DIR`, else `$XDG_CACHE_HOME/pilotbdft`, else ``~/.cache/pilotbdft``.

    Examples
    --------
    >>> import os
    >>> before = os.environ.get("PILOTBDFT_CACHE_DIR")
    >>> os.environ["PILOTBDFT_CACHE_DIR"] = "/tmp/pilotbdft-example-cache"
    >>> str(cache_root())
    '/tmp/pilotbdft-example-cache'
    >>> _ = os.environ.pop("PILOTBDFT_CACHE_DIR") if before is None else os.environ.update(
    ...     PILOTBDFT_CACHE_DIR=before)
    """
    root = os.environ.get("PILOTBDFT_CACHE_DIR")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "pilotbdft")
    return Path(root)


def cache_folder(kind: str) -> Path:
    """The folder of one kind of kept entries (not created here).

    Parameters
    ----------
    kind : str
        A key of `FOLDERS`.

    Returns
    -------
    pathlib.Path
        ``cache_root() / kind``.

    Raises
    ------
    KeyError
        `kind` is not a folder of `FOLDERS`.

    Examples
    --------
    >>> cache_folder("steady").name
    'steady'
    """
    if kind not in FOLDERS:
        raise KeyError(f"{kind!r} is not a folder of the cache (FOLDERS: {', '.join(FOLDERS)})")
    return cache_root() / kind
