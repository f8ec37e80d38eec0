"""Arrays kept between processes in the documented cache.

Some numbers are slow to derive and fixed by their inputs: a harmonic-balance problem's
linearisation and invariant leaf at a point (`analysis.steady`), an operating point from
the reference pose (`analysis.operating`). `kept_arrays` keeps each as one ``.npz`` in a
folder of the cache (`pilotbdft._cache.FOLDERS`), named by the sha256 of its key, with the
key stored inside. A file that cannot be read, whose stored key differs or whose arrays the
caller rejects is derived again and rewritten; one that cannot be written costs the
derivation next time, nothing else.
"""
from __future__ import annotations

import hashlib
import zipfile

import numpy as np

from pilotbdft._cache import cache_folder
from pilotbdft.io.files import atomic_path

__all__ = ["kept_arrays"]

_UNREADABLE = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)


def kept_arrays(folder: str, kind: str, key: str, make, accept=None) -> dict:
    """``make()`` (a dict of arrays and strings), kept under (kind, key); read back when kept.

    Parameters
    ----------
    folder : str
        The cache folder (a key of `pilotbdft._cache.FOLDERS`).
    kind : str
        What is kept (the file name's start: "linear", "leaf", "point").
    key : str
        Everything that determines the arrays, as text (a digest or more).
    make : callable
        Derives the dict when it is not kept.
    accept : callable, optional
        Takes the kept dict; False: it is derived again and rewritten.

    Returns
    -------
    dict
        Name -> numpy array (text as a 0-d ``<U`` array).

    Examples
    --------
    >>> import os, tempfile
    >>> before = os.environ.get("PILOTBDFT_CACHE_DIR")
    >>> os.environ["PILOTBDFT_CACHE_DIR"] = tempfile.mkdtemp()
    >>> kept_arrays("steady", "demo", "k1", lambda: {"a": np.arange(3.0)})["a"].tolist()
    [0.0, 1.0, 2.0]
    >>> kept_arrays("steady", "demo", "k1", lambda: 1 / 0)["a"].tolist()   # read back, not made
    [0.0, 1.0, 2.0]
    >>> kept_arrays("steady", "demo", "k1", lambda: {"a": np.ones(1)},
    ...             accept=lambda kept: kept["a"].size == 1)["a"].tolist()   # rejected: made
    [1.0]
    >>> _ = os.environ.pop("PILOTBDFT_CACHE_DIR") if before is None else os.environ.update(
    ...     PILOTBDFT_CACHE_DIR=before)
    """
    path = cache_folder(folder) / f"{kind}_{hashlib.sha256(key.encode()).hexdigest()[:40]}.npz"
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["_key"]) == key:
                kept = {k: f[k] for k in f.files if k != "_key"}
                if accept is None or accept(kept):
                    return kept
    except _UNREADABLE:
        pass   # not kept yet, or a file cut short: derived again and rewritten
    made = {k: np.asarray(v) for k, v in make().items()}
    try:
        with atomic_path(path) as tmp:
            # compressed: a leaf's function text is ~0.9 MB, 61 kB so (13 ms to write, 4 ms
            # to read), and a population keeps one per pilot
            np.savez_compressed(tmp, _key=np.asarray(key), **made)
    except OSError:
        pass
    return made
