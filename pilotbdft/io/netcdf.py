"""Self-describing outputs: CF-annotated netCDF-4 (h5netcdf) and CSV with units in the headers.

Every variable and coordinate gets ``units`` and ``long_name`` (from ``VARIABLES`` or set by
the producer); a write refuses a variable without units rather than writing an anonymous
number. Global attributes carry the provenance: package version, a SHA-256 of the inputs,
the creation date (ISO 8601, UTC) and the CF convention version.

Per-setting BDFT datasets (``analysis.steady.sweep.to_dataset``) are combined by
``combine_settings`` into one dataset with an integer ``setting`` index and numeric
coordinates kp, kv, alpha, amplitude and pilot along it, and activations ``a0(setting,
muscle)`` on a numeric ``muscle`` coordinate (the Table 4 number).

CSV columns are named ``<name>_<unit tag>`` (``gain_rad_per_mps2``, ``time_s``,
``stick_angle_rad``); a column without a tag is dimensionless. ``UNIT_TAGS`` is the closed
table of tags, so ``read_csv`` recovers every unit.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd
import xarray as xr

from pilotbdft.io.provenance import CONVENTIONS, current_record, provenance, record_command
from pilotbdft.io.netcdf_plain import write_plain
from pilotbdft.io.units import udunits

__all__ = ["VARIABLES", "UNIT_TAGS", "CONVENTIONS", "describe", "provenance", "variable", "index_variable",
           "with_activations", "combine_settings", "write_netcdf", "read_netcdf",
           "csv_column", "parse_column", "write_csv", "read_csv", "MissingUnitsError",
           "cf_ready", "record_command", "udunits"]

# name -> (units, long_name); units are keys of io.units.UNITS (the UDUNITS-checked table).
VARIABLES: dict[str, tuple[str, str]] = {
    "frequency": ("Hz", "excitation frequency"),
    "order": ("1", "response frequency / excitation frequency (harmonic order)"),
    "gain": ("rad/(m/s^2)", "lateral BDFT gain: stick angle amplitude / lateral airframe "
                            "acceleration amplitude"),
    "phase": ("degree", "phase of the stick angle relative to the lateral acceleration "
                        "a(t) = A sin(2 pi f t)"),
    "residual_rms": ("rad", "RMS of the stick angle minus its fitted sinusoid at f"),
    "outside_power_share": ("1", "share of the stick angle's AC power not at the excitation "
                                 "frequency"),
    "cycles_used": ("1", "excitation cycles integrated to reach periodic steady state"),
    "converged": ("1", "periodic steady state reached within the tolerance"),
    "hb_residual": ("1", "harmonic balance: final relative residual (NaN: frequency marched)"),
    "harmonics": ("1", "harmonic balance: harmonics solved for (NaN: frequency marched)"),
    "floquet_max": ("1", "harmonic balance: largest Floquet multiplier modulus of the orbit "
                         "(< 1: stable; NaN: frequency marched)"),
    "hb_pin_exact": ("1", "harmonic balance: 1 = conserved quantities held exactly (on the "
                          "invariant leaf, or none to hold), 0 = to second order (drift pin; "
                          "NaN: frequency marched)"),
    "hb_oversample": ("1", "harmonic balance: the rates sampled at this many times the 2 H + 2 "
                           "instants of the harmonics solved for (aliasing; NaN: frequency "
                           "marched)"),
    "spectrum": ("rad", "one-sided amplitude spectrum of the steady stick angle"),
    "setting": ("1", "setting index"),
    "setting_label": ("1", "setting as a human-readable label"),
    "kp": ("1", "reflex gain on muscle stretch (eq. 57)"),
    "kv": ("1", "reflex gain on muscle lengthening speed (eq. 57)"),
    "alpha": ("1", "task factor on the stiffness and damping of the alpha joints"),
    "amplitude": ("m/s^2", "lateral airframe acceleration amplitude"),
    "pilot": ("1", "1 = arm on the stick, 0 = bare stick"),
    "equilibrium_max_rate": ("1", "largest state rate left at the static equilibrium "
                                  "(state units per second)"),
    "muscle": ("1", "muscle number (the chapter's Table 4 numbering)"),
    "muscle_label": ("1", "muscle label (MoBL-ARMS name or merged heads)"),
    "muscle_name": ("1", "anatomical muscle name"),
    "a0": ("1", "initial (reference) muscle activation"),
    "a0_origin": ("1", "where a0 came from: optimised (eq. 59), given, or none"),
    "time": ("s", "time"),
    "pilot_index": ("1", "virtual pilot index"),
}
_FLAGS = {"converged": ((0, 1), "not_converged converged"),
          "pilot": ((0, 1), "bare_stick pilot")}
# CF attributes of variables: as a global attribute such a name would be misread
_CF_VARIABLE_ATTRS = {"axis": "excitation_axis", "units": "global_units",
                      "positive": "global_positive", "calendar": "global_calendar",
                      "bounds": "global_bounds", "coordinates": "global_coordinates",
                      "standard_name": "global_standard_name", "long_name": "global_long_name"}

# unit -> CSV suffix; "" (dimensionless) has no suffix.
UNIT_TAGS: dict[str, str] = {
    "s": "s", "Hz": "hz", "rad": "rad", "degree": "deg", "deg": "deg", "m": "m",
    "m/s": "mps", "m/s^2": "mps2", "rad/s": "radps", "rad/(m/s^2)": "rad_per_mps2",
    "N": "n", "N*m": "nm", "N*m/rad": "nm_per_rad", "N*m*s/rad": "nms_per_rad", "N/m": "n_per_m",
    "N*s/m": "ns_per_m", "J": "j", "W": "w", "kg": "kg", "kg*m^2": "kgm2", "kg*m/s": "kgmps",
    "N*m*s": "nms",
}
_TAG_UNIT = {"deg": "degree", **{t: u for u, t in UNIT_TAGS.items() if u != "deg"}}


class MissingUnitsError(ValueError):
    """A variable or coordinate has no ``units`` attribute and none is known for its name."""


def variable(dims, data, attrs=None) -> xr.Variable:
    """A Variable of plain numpy data, made without xarray's duck-array discovery.

    ``xr.Variable(dims, data)`` asks, for each new array, whether it is a dask array, and
    the first such question imports dask.array (~0.5 s) when dask is installed. For data
    already a numeric, boolean or text numpy array (not object, datetime or masked: those
    xarray converts) the result is the same Variable (``fastpath``, which takes the array
    as it is), so the BDFT job builds its datasets from these.

    Parameters
    ----------
    dims : str or tuple of str
        The dimension names.
    data : array_like
        The values; converted with ``np.asarray`` (a list of strings becomes a ``<U``
        array, as xarray makes it).
    attrs : dict, optional
        The attributes.

    Returns
    -------
    xarray.Variable

    Examples
    --------
    >>> v = variable("frequency", [1.0, 2.0], {"units": "Hz"})
    >>> v.identical(xr.Variable("frequency", [1.0, 2.0], {"units": "Hz"}))
    True
    >>> variable("muscle", ["DELT1", "TRIlong"]).dtype
    dtype('<U7')
    """
    if isinstance(data, np.ma.MaskedArray):
        return xr.Variable(dims, data, attrs)   # xarray's conversions apply
    data = np.asarray(data)
    if data.dtype.kind in "OMm":
        return xr.Variable(dims, data, attrs)
    return xr.Variable(dims, data, attrs, fastpath=True)


def index_variable(dim, values, attrs=None) -> xr.IndexVariable:
    """A dimension coordinate of numeric values, made without xarray's chunked-array check.

    xarray makes a dimension coordinate's pandas index from its array after asking whether
    the array is a dask collection, and that question imports dask (~0.16 s). Given the
    pandas index itself it asks nothing; the coordinate is the same.

    Parameters
    ----------
    dim : str
        The dimension (and the coordinate's name).
    values : array_like
        Numeric values, one per position along `dim`.
    attrs : dict, optional
        The attributes.

    Returns
    -------
    xarray.IndexVariable

    Examples
    --------
    >>> v = index_variable("frequency", [1.0, 2.0], {"units": "Hz"})
    >>> v.identical(xr.IndexVariable("frequency", [1.0, 2.0], {"units": "Hz"})), v.dtype
    (True, dtype('float64'))
    """
    values = np.asarray(values)
    if values.dtype.kind not in "fiu" or values.ndim != 1:
        return xr.IndexVariable(dim, values, attrs)
    return xr.IndexVariable(dim, pd.Index(values), attrs, fastpath=True)


# ------------------------------------------------------------------------ annotation
def describe(ds: xr.Dataset, extra: Mapping[str, tuple[str, str]] | None = None) -> xr.Dataset:
    """A copy of ``ds`` with units and long names filled in from ``VARIABLES`` (and
    ``extra``) wherever the producer did not set them; existing attributes are kept."""
    table = {**VARIABLES, **(extra or {})}
    out = ds.copy()
    for name in list(out.variables):
        attrs = out[name].attrs
        units, long_name = table.get(str(name), (None, None))
        if units is not None:
            attrs.setdefault("units", units)
        if isinstance(attrs.get("units"), str):
            attrs["units"] = udunits(attrs["units"])
        if long_name is not None:
            attrs.setdefault("long_name", long_name)
        attrs.setdefault("long_name", str(name).replace("_", " "))
        if str(name) in _FLAGS and out[name].dtype.kind in "bi":
            attrs.setdefault("flag_values", np.array(_FLAGS[str(name)][0], np.int8))
            attrs.setdefault("flag_meanings", _FLAGS[str(name)][1])
    return out


def _fixed_type(var: xr.Variable) -> xr.Variable:
    """CF 1.8 types: 64-bit integers as int32 (when they fit); flag values of the type the
    variable is stored as (booleans: int8, as xarray stores them); no units on text."""
    var = var.copy(deep=False)
    if var.dtype.kind in "iu" and var.dtype.itemsize == 8 and var.chunks is None:
        values = var.values
        if values.size == 0 or np.abs(values).max() < 2 ** 31:   # as var.astype(np.int32)
            var = (index_variable(var.dims[0], values.astype(np.int32), var.attrs)
                   if isinstance(var, xr.IndexVariable) else
                   variable(var.dims, values.astype(np.int32), var.attrs))
    attrs = dict(var.attrs)
    if "flag_values" in attrs and var.dtype.kind in "biu":
        stored = np.int8 if var.dtype.kind == "b" else var.dtype
        attrs["flag_values"] = np.asarray(attrs["flag_values"], stored)
    if var.dtype.kind in "OUS":
        attrs.pop("units", None)
    var.attrs = attrs
    return var


def cf_ready(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` as CF-1.8 wants it: CF types (`_fixed_type`; booleans stay, xarray stores
    them as int8), no ``_FillValue`` on
    coordinates, no global attribute named like a variable attribute (``axis`` becomes
    ``excitation_axis``), a title and the provenance (`io.provenance.provenance`: history,
    the job's inputs hash inside a job, else the producer's or one of the file's inputs).

    Parameters
    ----------
    ds : xarray.Dataset
        A described dataset (`describe`).

    Returns
    -------
    xarray.Dataset
        A copy, ready for `write_netcdf` or Zarr.

    Examples
    --------
    >>> ds = cf_ready(describe(xr.Dataset({"converged": ("frequency", [True, False])},
    ...                                   coords={"frequency": [1.0, 2.0]})))
    >>> ds["converged"].attrs["flag_values"].dtype, ds["converged"].attrs["flag_values"].tolist()
    (dtype('int8'), [0, 1])
    >>> ds.attrs["Conventions"], ds["frequency"].encoding["_FillValue"]
    ('CF-1.8', None)
    """
    out = ds.copy()
    for name in list(out.variables):
        fixed = _fixed_type(out[name].variable)
        fixed.encoding = {k: v for k, v in out[name].encoding.items() if k != "dtype"}
        out[name] = fixed
    for name in out.coords:
        out[name].encoding["_FillValue"] = None
    attrs = {_CF_VARIABLE_ATTRS.get(k, k): v for k, v in out.attrs.items()}
    attrs.setdefault("title", "pilotbdft results")
    given = "inputs_sha256" in attrs   # the producer's own hash of its inputs is kept
    prov = provenance(inputs=None if given else _inputs_of(out, attrs))
    merged = {**prov, **attrs, "Conventions": CONVENTIONS}
    if current_record() is not None:   # inside a job: its inputs hash and import report
        merged.update({k: prov[k] for k in ("inputs_sha256", "opensim_import") if k in prov})
    merged["history"] = _history(attrs.get("history"), prov["history"])
    out.attrs = merged
    return out


def _history(old, line: str) -> str:
    """CF history: the earlier lines of a file read and written again, then this run's
    line (not repeated when the producer already put this command's line)."""
    if not old:
        return line
    last = str(old).splitlines()[-1]
    return str(old) if last.split(": ", 1)[-1] == line.split(": ", 1)[-1] else f"{old}\n{line}"


_VOLATILE = ("date_created", "history", "inputs_sha256")


def _inputs_of(ds: xr.Dataset, attrs: Mapping) -> dict:
    """What a file's results were computed from: its coordinates (settings, frequencies,
    muscles, ...) and its global attributes other than dates and history."""
    return {"coords": {str(n): ds[n].values for n in ds.coords},
            "attrs": {k: _jsonable(v) if isinstance(v, np.ndarray) else v
                      for k, v in attrs.items() if k not in _VOLATILE}}


def _check_units(ds: xr.Dataset) -> None:
    missing = [str(n) for n in ds.variables if "units" not in ds[n].attrs]
    if missing:
        raise MissingUnitsError(f"no units for {', '.join(missing)}: set attrs['units'] "
                                "(\"1\" for dimensionless)")


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def with_activations(ds: xr.Dataset, a0, muscles) -> xr.Dataset:
    """Add ``a0(muscle)`` on a numeric muscle coordinate. ``muscles``: a sequence of
    ``pilot.params.Muscle`` (or objects with number, label and name), one per a0 value."""
    muscles = list(muscles)
    a0 = np.asarray(a0, float).ravel()
    if a0.size != len(muscles):
        raise ValueError(f"{a0.size} activations for {len(muscles)} muscles")
    out = ds.assign_coords(
        muscle=index_variable("muscle", np.array([int(m.number) for m in muscles]), dict(zip(
            ("units", "long_name"), VARIABLES["muscle"]))),
        muscle_label=variable("muscle", [str(m.label) for m in muscles], {
            "units": "1", "long_name": VARIABLES["muscle_label"][1]}),
        muscle_name=variable("muscle", [str(m.name) for m in muscles], {
            "units": "1", "long_name": VARIABLES["muscle_name"][1]}))
    return out.assign(a0=variable("muscle", a0, {"units": "1", "long_name": VARIABLES["a0"][1]}))


_SETTING_ATTRS = {"kp": "kp", "kv": "kv", "alpha": "alpha", "amplitude_mps2": "amplitude",
                  "pilot": "pilot", "equilibrium_max_rate": "equilibrium_max_rate"}


_MUSCLE_COORDS = ("muscle_label", "muscle_name")


def combine_settings(datasets: Iterable[xr.Dataset]) -> xr.Dataset:
    """One dataset from per-setting BDFT datasets: integer ``setting`` index with numeric
    kp, kv, alpha, amplitude, pilot (and the label) as coordinates along it. Attributes
    equal in all inputs stay attributes; those that differ (or are missing in some) become
    coordinates along ``setting`` too, so nothing is dropped."""
    datasets = list(datasets)
    if not datasets:
        raise ValueError("no datasets to combine")
    keys = list(dict.fromkeys(k for d in datasets for k in d.attrs))
    varying = [k for k in keys if k in _SETTING_ATTRS or k == "setting" or any(
        k not in d.attrs or not _same(d.attrs[k], datasets[0].attrs.get(k)) for d in datasets)]
    coords = {}
    for key in varying:
        name = _SETTING_ATTRS.get(key, "setting_label" if key == "setting" else key)
        vals = [d.attrs.get(key) for d in datasets]
        if all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in vals):
            coords[name] = variable("setting", np.asarray(vals, int if name == "pilot" else float))
        else:
            coords[name] = variable("setting", ["" if v is None else str(v) for v in vals])
    for key, name in _SETTING_ATTRS.items():   # the setting's numbers, always present
        coords.setdefault(name, variable("setting", np.full(len(datasets), np.nan)))
    parts, muscle_coords = [], {}
    for i, d in enumerate(datasets):
        d = d.copy()
        d.attrs = {k: v for k, v in d.attrs.items() if k not in varying}
        for name in _MUSCLE_COORDS:  # the same for every setting: attach once, after concat
            if name in d.coords:
                muscle_coords.setdefault(name, d[name].variable)
                d = d.drop_vars(name)
        parts.append(d.expand_dims(setting=[i]))
    out = xr.concat(parts, dim="setting", join="outer", combine_attrs="drop_conflicts",
                    coords="minimal", data_vars="all",
                    fill_value={"converged": False} if "converged" in datasets[0] else None)
    out = out.assign_coords({k: v for k, v in muscle_coords.items() if "muscle" in out.dims})
    out = out.assign_coords(coords)
    for name in (*coords, "setting"):
        units, long_name = VARIABLES.get(name, (None, name.replace("_", " ")))
        if units is None and out[name].dtype.kind in "OUS":
            units = "1"
        if units is not None:
            out[name].attrs.update(units=units)
        out[name].attrs.update(long_name=long_name)
    return describe(out)


def _same(a, b) -> bool:
    try:
        return bool(np.all(np.asarray(a) == np.asarray(b)))
    except (TypeError, ValueError):
        return False


# ----------------------------------------------------------------------------- netCDF
def write_netcdf(ds: xr.Dataset, path, attrs: Mapping | None = None) -> Path:
    """Write ``ds`` as netCDF-4 (h5netcdf engine) with units checked on every variable and
    provenance merged into the global attributes; written to a temporary file in the same
    directory and renamed, so a reader never sees a half-written file."""
    from pilotbdft.io.files import atomic_path
    path = Path(path)
    ds = describe(ds)
    ds.attrs = {**ds.attrs, **dict(attrs or {})}
    _check_units(ds)
    ds = _encodable(cf_ready(ds))
    with atomic_path(path) as tmp:
        if any(v.chunks is not None for v in ds.variables.values()):   # dask: its writer
            ds.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)
        elif not write_plain(ds, tmp):   # numpy data, encoded by xarray's rules (no dask)
            _to_h5netcdf(ds, tmp)
    return path


def _to_h5netcdf(ds: xr.Dataset, path) -> None:
    """``ds.to_netcdf(path, engine="h5netcdf", invalid_netcdf=False)`` for in-memory (not
    chunked) data, without its question which dask scheduler is active (which imports
    dask.distributed, ~0.3 s, when dask is installed): the same store, opened with
    xarray's HDF5 lock (the lock of a threaded or absent scheduler), filled by the same
    `dump_to_store` and closed."""
    from xarray.backends import H5NetCDFStore
    from xarray.backends.locks import HDF5_LOCK
    store = H5NetCDFStore.open(str(path), mode="w", format="NETCDF4", lock=HDF5_LOCK,
                               invalid_netcdf=False)
    try:
        ds.dump_to_store(store)
    finally:
        store.close()


def _encodable(ds: xr.Dataset) -> xr.Dataset:
    """Attribute values netCDF can hold: bools as ints, None dropped, tables as JSON text."""
    def value(v):
        if isinstance(v, (bool, np.bool_)):
            return int(v)
        numbers = isinstance(v, (list, tuple)) and all(
            isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in v)
        if isinstance(v, (dict, list, tuple)) and not numbers:
            return json.dumps(v, default=_jsonable)
        return v

    ds = ds.copy()
    ds.attrs = {k: value(v) for k, v in ds.attrs.items() if v is not None}
    for n in ds.variables:
        ds[n].attrs = {k: value(v) for k, v in ds[n].attrs.items() if v is not None}
    return ds


def read_netcdf(path) -> xr.Dataset:
    """Read a file written by ``write_netcdf`` fully into memory (the file is closed); a
    CF time coordinate (``s since <epoch>``) stays in its numbers, with its units."""
    with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as ds:
        return ds.load()


# -------------------------------------------------------------------------------- CSV
def csv_column(name: str, unit: str) -> str:
    """``name`` with its unit tag (``gain``, ``rad/(m/s^2)`` -> ``gain_rad_per_mps2``);
    dimensionless (``1``) gets no tag. Unknown units are refused, not guessed."""
    unit = "1" if unit in ("", "-", "1", None) else unit
    if unit == "1":
        return name
    if unit not in UNIT_TAGS:
        raise MissingUnitsError(f"{name}: no CSV tag for unit {unit!r} (known: {', '.join(UNIT_TAGS)})")
    tag = UNIT_TAGS[unit]
    return name if name.endswith(f"_{tag}") else f"{name}_{tag}"


def parse_column(column: str) -> tuple[str, str]:
    """(name, unit) of a CSV column written by ``csv_column`` (longest matching tag)."""
    for tag in sorted(_TAG_UNIT, key=len, reverse=True):
        if column.endswith(f"_{tag}") and len(column) > len(tag) + 1:
            return column[: -len(tag) - 1], _TAG_UNIT[tag]
    return column, "1"


def write_csv(table, path, units: Mapping[str, str] | None = None) -> Path:
    """Write a DataFrame (or a 1-D Dataset) with unit-tagged column names. ``units`` maps
    column -> unit; a Dataset's own ``units`` attributes are used otherwise. Every column
    must have a unit (``"1"`` for dimensionless, or a string/boolean column)."""
    units = dict(units or {})
    if isinstance(table, xr.Dataset):
        ds = describe(table)
        units = {**{str(n): ds[n].attrs.get("units") for n in ds.variables}, **units}
        table = ds.to_dataframe().reset_index()
    frame = pd.DataFrame(table)
    names = {}
    for col in frame.columns:
        unit = units.get(col)
        if unit is None and frame[col].dtype.kind in "OUSb":
            unit = "1"
        if unit is None:
            raise MissingUnitsError(f"CSV column {col!r} has no unit")
        names[col] = csv_column(str(col), unit)
    from pilotbdft.io.files import atomic_path
    path = Path(path)
    with atomic_path(path) as tmp:
        frame.rename(columns=names).to_csv(tmp, index=False)
    return path


def read_csv(path) -> pd.DataFrame:
    """A CSV written by ``write_csv``: columns renamed to plain names, units in
    ``frame.attrs['units']`` (name -> unit)."""
    frame = pd.read_csv(path)
    parsed = {c: parse_column(str(c)) for c in frame.columns}
    frame = frame.rename(columns={c: n for c, (n, _) in parsed.items()})
    frame.attrs["units"] = {n: u for n, u in parsed.values()}
    return frame
