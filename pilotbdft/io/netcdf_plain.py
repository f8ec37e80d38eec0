"""netCDF-4 of a plain in-memory dataset, written with h5netcdf directly.

xarray's writer encodes each variable through its CF coders, and each coder makes a new
Variable, whose constructor asks whether the data is a dask array: with dask installed,
the first such question imports dask.array (~0.45 s CPU, more than the rest of the write).
For the datasets the jobs write (`io.netcdf.write_netcdf` after `cf_ready`: numeric,
boolean and text numpy arrays, no encoding but coordinates' ``_FillValue: None``) the
encoding comes down to four rules, applied here as xarray applies them
(``xarray.conventions.encode_dataset_coordinates``, ``coding.variables``; checked against
xarray's own file in tests/test_io_netcdf.py):

* a floating-point variable gets ``_FillValue`` NaN unless its encoding sets one (None: none);
* a boolean one is stored as int8 with the attribute ``dtype = "bool"``;
* text is stored as variable-length strings;
* a data variable lists, in its ``coordinates`` attribute, the non-dimension coordinates
  whose dimensions are among its own (sorted by name).

Anything else (other encodings, dask data, object or time arrays, a coordinate no data
variable lists, names with spaces or slashes) is left to xarray: `write_plain` says so by
returning False.
"""
from __future__ import annotations

import numpy as np

__all__ = ["write_plain"]

_KINDS = "fiub" + "U"


def _plain(ds) -> bool:
    """Whether `ds` is one this module writes as xarray would."""
    names = [str(n) for n in ds.variables] + [str(d) for d in ds.dims]
    if any(" " in n or "/" in n for n in names) or "coordinates" in ds.attrs:
        return False
    for v in ds.variables.values():
        if v.chunks is not None or v.dtype.kind not in _KINDS or "coordinates" in v.attrs \
                or "_FillValue" in v.attrs or "dtype" in v.attrs:
            return False
        if any(k != "_FillValue" or val is not None for k, val in v.encoding.items()):
            return False
    extra = set(ds.coords) - set(ds.dims)
    listed = set().union(*(_coordinates(ds, k, extra) for k in ds.data_vars)) if ds.data_vars else set()
    return extra <= listed


def _coordinates(ds, name, extra) -> set:
    dims = set(ds.variables[name].dims)
    return {c for c in extra if set(ds.variables[c].dims) <= dims}


def write_plain(ds, path) -> bool:
    """Write `ds` as netCDF-4 with h5netcdf, encoded as xarray's ``to_netcdf(path,
    engine="h5netcdf", invalid_netcdf=False)`` encodes it (see the module docstring),
    when `ds` is plain; else write nothing.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset, in memory.
    path : str or Path
        The file to write (created or overwritten).

    Returns
    -------
    bool
        True when written; False when `ds` needs xarray's writer.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import xarray as xr
    >>> ds = xr.Dataset({"gain": ("f", [0.1, np.nan]), "ok": ("f", [True, False])},
    ...                 coords={"f": ("f", [1.0, 2.0])})
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "a.nc"
    >>> write_plain(ds, path)
    True
    >>> back = xr.open_dataset(path, engine="h5netcdf")
    >>> back["ok"].values.tolist(), bool(np.isnan(back["gain"].encoding["_FillValue"]))
    ([True, False], True)
    >>> back.close()
    """
    if not _plain(ds):
        return False
    import h5netcdf
    import h5py
    from xarray.backends.locks import HDF5_LOCK
    extra = set(ds.coords) - set(ds.dims)
    coords = set(ds.coords)
    sizes = {}
    for v in ds.variables.values():   # dimensions in the order xarray creates them
        sizes.update(zip(v.dims, v.shape))
    with HDF5_LOCK, h5netcdf.File(str(path), "w", invalid_netcdf=False,
                                  decode_vlen_strings=True) as f:
        for key, value in ds.attrs.items():
            f.attrs[key] = value
        for dim, size in sizes.items():
            f.dimensions[dim] = size
        for name, v in ds.variables.items():
            data, attrs = np.asarray(v.values), dict(v.attrs)
            if name not in coords:
                listed = sorted(str(c) for c in _coordinates(ds, name, extra))
                if listed:
                    attrs["coordinates"] = " ".join(listed)
            fill, dtype = None, data.dtype
            if data.dtype.kind == "b":
                attrs["dtype"] = "bool"
                data = data.astype("i1")
                dtype = data.dtype
            elif data.dtype.kind == "f" and "_FillValue" not in v.encoding:
                fill = data.dtype.type(np.nan)
            elif data.dtype.kind == "U":
                dtype, data = h5py.string_dtype(), data.astype(object)
            var = f.create_variable(str(name), dimensions=v.dims, dtype=dtype, fillvalue=fill)
            for key, value in attrs.items():
                var.attrs[key] = value
            var[...] = data
    return True
