"""Writers of result datasets, chosen by file suffix: a registry.

`write(ds, path)` writes an xarray Dataset in the format its suffix names. A new output
format is one `register_writer(Writer(...))` call in one module; jobs and the CLI's
`--export` option take their choices from here. Every writer leaves either the complete
file or no file (temporary name, then rename).
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import xarray as xr

from pilotbdft._registry import Registry

__all__ = ["Writer", "register_writer", "write", "writer_for", "suffixes"]


@dataclass(frozen=True)
class Writer:
    """`fn(ds, path)` writes `ds` to `path` (which ends in `suffix`); `description` is
    shown in help texts."""
    name: str
    suffix: str
    fn: Callable
    description: str


_WRITERS = Registry("writer")


def register_writer(writer: Writer) -> Writer:
    """Add (or replace) the writer for its suffix (e.g. ".nc")."""
    if not writer.suffix.startswith("."):
        raise ValueError(f"writer {writer.name!r}: suffix must start with '.', got {writer.suffix!r}")
    return _WRITERS.register(writer.suffix.lower(), writer)


def suffixes() -> list:
    """The registered suffixes."""
    return _WRITERS.names()


def writer_for(path) -> Writer:
    """The writer registered for the path's suffix."""
    suffix = Path(path).suffix.lower()
    if suffix not in _WRITERS:
        raise ValueError(f"no writer for {suffix or 'a file without suffix'!r} ({path}); "
                         f"known: {', '.join(_WRITERS.names())}")
    return _WRITERS.get(suffix)


def write(ds: xr.Dataset, path) -> Path:
    """Write a dataset with the writer registered for the path's suffix.

    Parameters
    ----------
    ds : xarray.Dataset
        What to write.
    path : path-like
        Target file; its suffix chooses the format (`.nc`, `.csv`, `.zarr`, `.json`, ...).

    Returns
    -------
    Path
        The path written.

    Examples
    --------
    >>> import tempfile, pathlib, xarray as xr
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "x.csv"
    >>> write(xr.Dataset({"gain": ("frequency", [0.1, 0.2])}, coords={"frequency": [1.0, 2.0]}), target).name
    'x.csv'
    """
    writer = writer_for(path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer.fn(ds, path)
    return path


def _netcdf(ds, path):
    from pilotbdft.io.netcdf import write_netcdf
    write_netcdf(ds, path)


def _csv(ds, path):
    from pilotbdft.io.netcdf import write_csv
    flat = ds.drop_vars([n for n in ds.data_vars if ds[n].ndim > _max_dims(ds)])
    write_csv(flat, path)   # atomic (io.files.atomic_path)


def _max_dims(ds):
    """CSV rows: the dimensions of the gain (setting x frequency); wider arrays such as the
    spectrum go to netCDF/Zarr."""
    return ds["gain"].ndim if "gain" in ds else 1


def _json(ds, path):
    """Strict JSON (NaN as null, `io.files.json_ready`); the attributes as in netCDF
    (`io.netcdf.cf_ready`: history, inputs hash)."""
    from pilotbdft.io.files import atomic_text, json_ready
    from pilotbdft.io.netcdf import cf_ready, describe
    atomic_text(path, json.dumps(json_ready(cf_ready(describe(ds)).to_dict(data="list")),
                                 indent=1, default=str, allow_nan=False))


def _zarr(ds, path):
    """A Zarr store is a directory: written beside, then renamed over any old one; CF
    attributes and provenance as in netCDF (`io.netcdf.cf_ready`)."""
    import shutil
    from pilotbdft.io.netcdf import _encodable, cf_ready, describe
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        _encodable(cf_ready(describe(ds))).to_zarr(tmp / "z", mode="w")
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp / "z", path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


register_writer(Writer("netcdf", ".nc", _netcdf, "netCDF-4 (h5netcdf) with CF attributes and units"))
register_writer(Writer("csv", ".csv", _csv, "CSV with unit-tagged columns (arrays up to the gain's dimensions)"))
register_writer(Writer("zarr", ".zarr", _zarr, "Zarr store (a directory) with CF attributes"))
register_writer(Writer("json", ".json", _json, "xarray's dict form as JSON (data, dims, attributes)"))
