"""The keys of what a harmonic-balance problem derives from its point and keeps between
processes (`io.kept.kept_arrays`).

Setting up a `PeriodicProblem` builds symbolic Jacobians of the reduced model twice: to
linearise it at the equilibrium (A, B) and to find the invariant leaf of the pin. On the
pilot that is ~0.45 s of a cold process's first sweep, for numbers fixed by the point:
the model, the parameters, the equilibrium and the code. They are kept in the documented
cache (``_cache.cache_folder("steady")``, one ``.npz`` per point and kind, `io.kept`),
keyed by the sha256 of the full model's serialized rates, the parameter and state vectors'
bytes, the problem's options, CasADi's version and the source hash of the harmonic-balance
code and everything it imports (`pilotbdft._code`): any change gives another key.
"""
from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["point_key", "rates_digest"]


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
