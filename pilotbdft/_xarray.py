"""xarray without importing dask on the first Dataset it builds or writes.

xarray asks, for every variable and index it wraps, whether the data is a dask array or a
dask collection, and to answer it imports dask.array (and dask.base) when dask is
installed: 1.2-1.8 s on this machine, more than a rerun of the main job otherwise spends.
Writing netCDF, it asks which dask scheduler is active, importing dask and distributed
(0.5-0.8 s) to find the answer "threaded", which picks the same lock as "none".
No dask array, collection or scheduler can exist before dask is imported, so
`lazy_dask_check()` answers from the modules already loaded: the same answer, without the
import. Anything that does use dask (the population job) imports it first, and from then
on the checks are xarray's own.
"""
from __future__ import annotations

import sys

__all__ = ["lazy_dask_check"]


def lazy_dask_check():
    """Make xarray's dask-array test lazy (idempotent; a no-op if xarray's internals are
    not as expected or xarray already loaded dask.array)."""
    try:
        from xarray.namedarray import pycompat
    except ImportError:   # pragma: no cover - another xarray layout: keep its behaviour
        return
    from xarray.namedarray import utils
    collection = getattr(utils, "is_dask_collection", None)
    if callable(collection) and not getattr(collection, "_lazy", False):
        def is_dask_collection(x):
            return "dask" in sys.modules and collection(x)
        is_dask_collection._lazy = True
        utils.is_dask_collection = is_dask_collection
    _lazy_scheduler()
    cache = getattr(pycompat, "_cached_duck_array_modules", None)
    if not isinstance(cache, dict) or "dask" in cache or "dask.array" in sys.modules:
        return
    cache["dask"] = _LazyDask()


def _lazy_scheduler():
    """xarray's get_dask_scheduler, answering None (no scheduler) while dask is not loaded."""
    try:
        from xarray.backends import locks, writers
    except ImportError:   # pragma: no cover - another xarray layout: keep its behaviour
        return
    real = getattr(locks, "get_dask_scheduler", None)
    if not callable(real) or getattr(real, "_lazy", False):
        return

    def get_dask_scheduler(get=None, collection=None):
        return real(get, collection) if "dask" in sys.modules else None
    get_dask_scheduler._lazy = True
    for module in (locks, writers):
        if getattr(module, "get_dask_scheduler", None) is real:
            module.get_dask_scheduler = get_dask_scheduler


class _LazyDask:
    """Stands for xarray's DuckArrayModule("dask") until dask.array is imported."""

    def _real(self):
        """xarray's own entry, which replaces this one from now on."""
        from xarray.namedarray import pycompat
        real = pycompat._cached_duck_array_modules["dask"] = pycompat.DuckArrayModule("dask")
        return real

    @property
    def type(self):
        """The dask array class, or () while no dask array can exist."""
        if "dask.array" not in sys.modules:
            return ()
        return self._real().type

    def __getattr__(self, name):   # module, version, available: xarray's own answer
        return getattr(self._real(), name)
