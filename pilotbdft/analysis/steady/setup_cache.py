"""What a harmonic-balance problem derives from its point, kept between processes.

Setting up a `PeriodicProblem` builds symbolic Jacobians of the reduced model twice: to
linearise it at the equilibrium (A, B) and to find the invariant leaf of the pin. On the
pilot that is ~0.45 s of a cold process's first sweep, for numbers fixed by the point:
the model, the parameters, the equilibrium and the code. They are kept in the documented
cache (``_cache.cache_folder("steady")``, one ``.npz`` per point and kind),
keyed by the sha256 of the full model's serialized rates, the parameter and state vectors'
bytes, the problem's options, CasADi's version and the source hash of the harmonic-balance
code and everything it imports (`pilotbdft._code`): any change gives another key. A file
that cannot be read, or whose stored key differs, is derived again and rewritten; one that
cannot be written costs the derivation next time, nothing else.
"""
from __future__ import annotations

import hashlib
import zipfile

import numpy as np

__all__ = ["point_key", "kept_arrays", "rates_digest"]

_UNREADABLE = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)


def rates_digest(eq) -> str:
    """sha256 of the model's serialized rates (its ``ode`` function), once per Equations
    object (serialising the pilot's takes ~0.02 s).

    Parameters
    ----------
    eq : Equations
        The model.

    Returns
    -------
    str
        64 hex digits.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> eq = build_pilot_model(with_pilot=False).equations()
    >>> rates_digest(eq) == hashlib.sha256(eq.function().serialize().encode()).hexdigest()
    True
    """
    from pilotbdft.bondgraph.memo import memo
    return memo(eq, "_rates_sha256",
                lambda: hashlib.sha256(eq.function().serialize().encode()).hexdigest())


def point_key(eq, pvec, x_eq, *options) -> str:
    """The key of what a problem of the full model `eq` derives at (pvec, x_eq).

    Parameters
    ----------
    eq : Equations
        The full model (not a reduction).
    pvec, x_eq : array_like
        Its parameter vector and equilibrium state.
    *options
        Further choices that change what is derived (reduce, output index), as text.

    Returns
    -------
    str
        40 hex digits.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> eq = build_pilot_model(with_pilot=False).equations()
    >>> p, x = eq.param_vector(None), np.zeros(eq.nx)
    >>> point_key(eq, p, x, True) == point_key(eq, p, x, True) != point_key(eq, p, x + 1e-12, True)
    True
    """
    import casadi as ca

    from pilotbdft._code import source_hash
    h = hashlib.sha256()
    for part in (rates_digest(eq), ca.__version__, source_hash("pilotbdft.analysis.steady.periodic"),
                 *map(repr, options)):
        h.update(part.encode() + b"\0")
    for a in (pvec, x_eq):
        h.update(np.ascontiguousarray(a, float).tobytes() + b"\0")
    return h.hexdigest()[:40]


def kept_arrays(kind: str, key: str, make) -> dict:
    """``make()`` (a dict of arrays and strings), kept under (kind, key); read back when kept.

    Parameters
    ----------
    kind : str
        What is kept (the file name's start: "linear", "leaf").
    key : str
        `point_key` and whatever else determines it.
    make : callable
        Derives the dict when it is not kept.

    Returns
    -------
    dict
        Name -> numpy array (text as a 0-d ``<U`` array).

    Examples
    --------
    >>> import os, tempfile
    >>> before = os.environ.get("PILOTBDFT_CACHE_DIR")
    >>> os.environ["PILOTBDFT_CACHE_DIR"] = tempfile.mkdtemp()
    >>> kept_arrays("demo", "k1", lambda: {"a": np.arange(3.0)})["a"].tolist()
    [0.0, 1.0, 2.0]
    >>> kept_arrays("demo", "k1", lambda: 1 / 0)["a"].tolist()   # read back, not made
    [0.0, 1.0, 2.0]
    >>> _ = os.environ.pop("PILOTBDFT_CACHE_DIR") if before is None else os.environ.update(
    ...     PILOTBDFT_CACHE_DIR=before)
    """
    from pilotbdft._cache import cache_folder
    from pilotbdft.io.files import atomic_path
    path = cache_folder("steady") / f"{kind}_{hashlib.sha256(key.encode()).hexdigest()[:40]}.npz"
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["_key"]) == key:
                return {k: f[k] for k in f.files if k != "_key"}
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
