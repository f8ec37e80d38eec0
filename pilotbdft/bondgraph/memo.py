"""Values derived from a model object, computed once and kept with it.

Building CasADi functions (Jacobians, compiled rates, reductions) of a model takes up to a
second; every analysis asks for them many times. `memo` keeps each one in the object's own
namespace under one attribute (``_memo``), so it is freed with the object and never shared
between models. An object that takes no attributes (a slotted stand-in) gets the value
anew each time.
"""
from __future__ import annotations

import contextlib

__all__ = ["memo", "forgetting"]

_MISSING = object()


def memo(obj, key, make, keep_if=None):
    """``make()``, computed once per object and key.

    Parameters
    ----------
    obj : object
        The model object the value derives from.
    key : hashable
        What the value is (a name, or a tuple with the arguments it depends on).
    make : callable
        Builds the value.
    keep_if : callable, optional
        A value for which it returns False is returned but not kept (asked again next time).

    Returns
    -------
    object
        The kept or newly made value.

    Examples
    --------
    >>> class Model: pass
    >>> m, calls = Model(), []
    >>> memo(m, "answer", lambda: calls.append(1) or 42), memo(m, "answer", lambda: 0)
    (42, 42)
    >>> len(calls)
    1
    """
    try:
        store = obj.__dict__.setdefault("_memo", {})
    except AttributeError:   # no instance namespace: nothing to keep it in
        return make()
    found = store.get(key, _MISSING)
    if found is not _MISSING:
        return found
    made = make()
    if keep_if is None or keep_if(made):
        store[key] = made
    return made


@contextlib.contextmanager
def forgetting(obj, drop):
    """A block after which the values it kept on `obj` under keys that `drop` accepts are
    dropped again (values kept before the block stay).

    Parameters
    ----------
    obj : object
        The model object.
    drop : callable
        Takes a key; True: a value kept under it in the block is dropped after it.

    Yields
    ------
    None

    Examples
    --------
    >>> class Model: pass
    >>> m = Model()
    >>> with forgetting(m, drop=lambda key: isinstance(key, tuple)):
    ...     memo(m, ("point", 1), lambda: "kept for the block")
    ...     memo(m, "rates", lambda: "kept for good")
    'kept for the block'
    'kept for good'
    >>> memo(m, ("point", 1), lambda: "made again"), memo(m, "rates", lambda: "made again")
    ('made again', 'kept for good')
    """
    store = obj.__dict__.setdefault("_memo", {}) if hasattr(obj, "__dict__") else {}
    before = set(store)
    try:
        yield
    finally:
        for key in set(store) - before:
            if drop(key):
                del store[key]
