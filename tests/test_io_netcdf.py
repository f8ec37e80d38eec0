"""Self-describing outputs: every variable written comes back with its units, long name and
numeric coordinates; per-setting datasets combine without losing attributes."""
import numpy as np
import pytest
import xarray as xr

from pilotbdft import __version__
from pilotbdft.analysis.steady.sweep import Setting, to_dataset
from pilotbdft.io.netcdf import (MissingUnitsError, combine_settings, csv_column, parse_column,
                                 provenance, read_csv, read_netcdf, with_activations, write_csv,
                                 write_netcdf)
from pilotbdft.io.store import inputs_hash
from pilotbdft.pilot.params import load_pilot

FREQS = [0.8, 2.0, 5.0]


def _bdft(setting, gains, n_orders=5):
    """A BDFT dataset from the real producer (sweep.to_dataset) with made-up numbers."""
    rows = {round(f, 9): {"gain_rad_per_mps2": g, "phase_deg": -20.0 * f, "residual_rms_rad": 1e-5,
                          "outside_power_share": 0.01, "cycles_used": 8, "converged": "True"}
            for f, g in zip(FREQS, gains)}
    spectra = {round(f, 9): np.linspace(0, g, n_orders) for f, g in zip(FREQS, gains)}
    return to_dataset(setting, FREQS, rows, spectra, cycles=4, eq_rate=1e-8)


@pytest.fixture(scope="module")
def combined():
    p = load_pilot()
    a = with_activations(_bdft(Setting(0.5, 0.0, 1.0, 1.0), [0.01, 0.03, 0.02]),
                         np.linspace(0.0, 0.15, 16), p.enabled_muscles)
    b = with_activations(_bdft(Setting(1.25, 0.1, 5.0, 2.0), [0.02, 0.04, 0.01]),
                         np.linspace(0.15, 0.0, 16), p.enabled_muscles)
    bare = _bdft(Setting(0.0, 0.0, 1.0, 1.0, False), [0.05, 0.2, 0.01], n_orders=3)
    for d in (a, b, bare):
        d.attrs["model"] = "default_pilot.toml"
    return combine_settings([a, b, bare])


def test_combined_has_numeric_setting_coordinates(combined):
    assert combined.sizes["setting"] == 3
    for name in ("setting", "kp", "kv", "alpha", "amplitude", "pilot", "muscle"):
        assert combined[name].dtype.kind in "if", name
    assert combined["kp"].values.tolist() == [0.5, 1.25, 0.0]
    assert combined["kv"].values.tolist() == [0.0, 0.1, 0.0]
    assert combined["alpha"].values.tolist() == [1.0, 5.0, 1.0]
    assert combined["amplitude"].values.tolist() == [1.0, 2.0, 1.0]
    assert combined["pilot"].values.tolist() == [1, 1, 0]
    assert combined["muscle"].values.tolist() == list(range(1, 17))
    assert combined["a0"].dims == ("setting", "muscle")
    assert np.isnan(combined["a0"].sel(setting=2)).all()       # the bare stick has no muscles
    assert combined["a0"].sel(setting=1, muscle=1) == pytest.approx(0.15)
    # the kept common attribute, and the per-setting ones moved to coordinates
    assert combined.attrs["model"] == "default_pilot.toml"
    assert "kp" not in combined.attrs and "setting" not in combined.attrs
    # select by a physical value, not by a label
    sel = combined.where(combined.kp == 1.25, drop=True)
    assert sel["gain"].values.ravel().tolist() == [0.02, 0.04, 0.01]


def test_netcdf_round_trip_keeps_units_coords_and_provenance(combined, tmp_path):
    inputs = {"model": "default", "freqs": FREQS}
    path = write_netcdf(combined, tmp_path / "bdft.nc", provenance(inputs=inputs))
    assert [p.name for p in tmp_path.iterdir()] == ["bdft.nc"]    # no temporary file left
    back = read_netcdf(path)
    for name in back.variables:
        # CF: text has no units; every number has them
        assert bool(back[name].attrs.get("units")) != (back[name].dtype.kind in "OUS"), name
        assert back[name].attrs.get("long_name"), name
    assert back["gain"].attrs["units"] == "rad/(m/s^2)"
    assert back["phase"].attrs["units"] == "degree"
    assert back["frequency"].attrs["units"] == "Hz"
    assert back["amplitude"].attrs["units"] == "m/s^2"
    assert back["converged"].dtype == bool
    xr.testing.assert_equal(back, combined)
    for name in combined.variables:
        np.testing.assert_array_equal(back[name].values, combined[name].values)
    assert back.attrs["Conventions"].startswith("CF-")
    assert back.attrs["pilotbdft_version"] == __version__
    assert back.attrs["inputs_sha256"] == inputs_hash(inputs=inputs)
    assert back.attrs["model"] == "default_pilot.toml"
    assert back.attrs["date_created"].endswith("+00:00")


def test_write_refuses_a_variable_without_units(tmp_path):
    ds = xr.Dataset({"mystery": ("x", [1.0, 2.0])}, coords={"x": ("x", [0, 1], {"units": "m"})})
    with pytest.raises(MissingUnitsError, match="mystery"):
        write_netcdf(ds, tmp_path / "bad.nc")
    assert not list(tmp_path.iterdir())


def test_failed_write_keeps_the_previous_file(combined, tmp_path):
    path = write_netcdf(combined, tmp_path / "bdft.nc")
    before = path.read_bytes()
    bad = combined.assign(mystery=("setting", [1.0, 2.0, 3.0]))
    with pytest.raises(MissingUnitsError):
        write_netcdf(bad, path)
    assert path.read_bytes() == before


@pytest.mark.parametrize("name, unit, column", [
    ("gain", "rad/(m/s^2)", "gain_rad_per_mps2"), ("time", "s", "time_s"),
    ("stick_angle", "rad", "stick_angle_rad"), ("frequency", "Hz", "frequency_hz"),
    ("phase", "degree", "phase_deg"), ("a0", "1", "a0"), ("tension", "N", "tension_n"),
    ("amplitude", "m/s^2", "amplitude_mps2")])
def test_csv_columns_round_trip(name, unit, column):
    assert csv_column(name, unit) == column
    assert parse_column(column) == (name, unit)


def test_csv_round_trip_from_a_dataset(combined, tmp_path):
    one = combined.sel(setting=0)[["gain", "phase", "converged"]].drop_vars(
        [c for c in combined.coords if c not in ("frequency",)], errors="ignore")
    path = write_csv(one, tmp_path / "bdft.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["frequency_hz", "gain_rad_per_mps2", "phase_deg", "converged"]
    back = read_csv(path)
    assert back.attrs["units"] == {"frequency": "Hz", "gain": "rad/(m/s^2)", "phase": "degree",
                                   "converged": "1"}
    np.testing.assert_allclose(back["gain"], one["gain"].values)


def test_csv_refuses_unknown_units(tmp_path):
    import pandas as pd
    with pytest.raises(MissingUnitsError):
        write_csv(pd.DataFrame({"x": [1.0]}), tmp_path / "x.csv")
    with pytest.raises(MissingUnitsError):
        write_csv(pd.DataFrame({"x": [1.0]}), tmp_path / "x.csv", units={"x": "furlong"})


def test_attributes_that_differ_become_setting_coordinates():
    a = _bdft(Setting(0.5, 0.0, 1.0, 1.0), [0.01, 0.03, 0.02])
    b = _bdft(Setting(0.0, 0.0, 1.0, 1.0, False), [0.05, 0.2, 0.01])
    a.attrs.update(a0_origin="optimised", model="m.toml")
    b.attrs.update(model="m.toml")
    c = combine_settings([a, b])
    assert c["a0_origin"].values.tolist() == ["optimised", ""]
    assert c.attrs["model"] == "m.toml" and "a0_origin" not in c.attrs
    assert c["a0_origin"].attrs["units"] == "1"


def test_netcdf_write_plain_and_chunked(tmp_path):
    """A plain and a dask-chunked Dataset both write as netCDF (h5netcdf) and read back.
    (pilotbdft once replaced xarray's dask checks so that a plain write did not import
    dask and distributed, 0.5-0.8 s; it patches no other library now, so it pays that.)"""
    import xarray as xr
    for ds in (xr.Dataset({"a": ("x", np.arange(4.0))}),
               xr.Dataset({"a": ("x", np.arange(4.0))}).chunk({"x": 2})):
        path = tmp_path / "a.nc"
        ds.to_netcdf(path, engine="h5netcdf")
        with xr.open_dataset(path, engine="h5netcdf") as back:
            assert back["a"].values.tolist() == [0.0, 1.0, 2.0, 3.0]


def test_a_file_written_again_keeps_its_history_and_appends_a_line(combined, tmp_path):
    """CF 2.6.2: history is an audit trail, one line per program that wrote the file; a
    dataset read back and written again by another command keeps the earlier line."""
    from pilotbdft.io.provenance import record_command
    try:
        record_command(["pilotbdft", "bdft", "--out", str(tmp_path / "a")])
        first = read_netcdf(write_netcdf(combined, tmp_path / "a.nc"))
        record_command(["pilotbdft", "study", "--out", str(tmp_path / "b")])
        second = read_netcdf(write_netcdf(first, tmp_path / "b.nc"))
    finally:
        record_command(None)
    from pilotbdft.io.provenance import portable_path
    lines = second.attrs["history"].splitlines()
    assert lines[0] == first.attrs["history"]
    assert [line.split(": ", 1)[1] for line in lines] == [
        f"pilotbdft bdft --out {portable_path(tmp_path / 'a')} (pilotbdft {__version__})",
        f"pilotbdft study --out {portable_path(tmp_path / 'b')} (pilotbdft {__version__})"]
    assert str(tmp_path) not in second.attrs["history"]   # no machine folders


def _raw(path):
    """A netCDF file as stored (no CF decoding), read fully into memory."""
    with xr.open_dataset(path, engine="h5netcdf", decode_cf=False) as ds:
        return ds.load()


def test_own_store_writes_what_to_netcdf_writes(combined, tmp_path):
    """write_netcdf fills xarray's h5netcdf store itself (no dask scheduler question); the
    file holds what xarray's own ``to_netcdf`` writes from the same prepared dataset: the
    same variables, encoded values, dtypes and attributes, as stored and as decoded."""
    from pilotbdft.io.netcdf import _encodable, _to_h5netcdf, cf_ready, describe
    from pilotbdft.io.netcdf_plain import write_plain
    ds = _encodable(cf_ready(describe(combined)))
    ds.to_netcdf(tmp_path / "ref.nc", engine="h5netcdf", invalid_netcdf=False)
    _to_h5netcdf(ds, tmp_path / "store.nc")
    assert write_plain(ds, tmp_path / "plain.nc")
    ref = _raw(tmp_path / "ref.nc")
    for own in ("store.nc", "plain.nc"):
        got = _raw(tmp_path / own)
        assert got.identical(ref), own
        assert list(got.variables) == list(ref.variables)
        assert {k: (v.dtype, v.encoding.get("_FillValue", "none")) for k, v in got.variables.items()} \
            == {k: (v.dtype, v.encoding.get("_FillValue", "none")) for k, v in ref.variables.items()}
        assert read_netcdf(tmp_path / own).identical(read_netcdf(tmp_path / "ref.nc"))
    _same_hdf5(tmp_path / "plain.nc", tmp_path / "ref.nc")


def _same_hdf5(a, b):
    """Two HDF5 files with the same objects, types, values and attributes (dimension
    lists and references compared by the names they point to; h5netcdf's own version
    attribute left out)."""
    import h5py

    def table(path):
        out = {}
        with h5py.File(path, "r") as f:
            def visit(name, obj):
                attrs = {}
                for k, v in obj.attrs.items():
                    if k in ("DIMENSION_LIST", "REFERENCE_LIST"):
                        v = sorted(str(f[r[0] if k == "REFERENCE_LIST" else r].name) for r in
                                   (v if k == "REFERENCE_LIST" else [x for row in v for x in row]))
                    attrs[k] = np.asarray(v).tolist() if not isinstance(v, list) else v
                out[name] = (str(obj.dtype), obj.shape, np.asarray(obj[()]).tolist(), attrs)
            f.visititems(visit)
            out["/"] = {k: np.asarray(v).tolist() for k, v in f.attrs.items() if k != "_NCProperties"}
        return out
    ta, tb = table(a), table(b)
    assert ta.keys() == tb.keys()
    for k in ta:
        assert repr(ta[k]) == repr(tb[k]), k


def test_plain_writer_leaves_other_datasets_to_xarray(tmp_path):
    """Encodings, object data and a coordinate no data variable lists go to xarray."""
    from pilotbdft.io.netcdf_plain import write_plain
    base = xr.Dataset({"a": ("x", np.arange(3.0))}, coords={"x": ("x", np.arange(3.0))})
    zipped = base.copy()
    zipped["a"].encoding["zlib"] = True
    lonely = base.assign_coords(c=("y", np.arange(2.0)))
    text = base.assign(s=("x", np.array(["a", None, "c"], dtype=object)))
    for ds in (zipped, lonely, text):
        assert not write_plain(ds, tmp_path / "x.nc")
    assert not (tmp_path / "x.nc").exists()


def test_write_netcdf_of_chunked_data_uses_xarrays_writer(tmp_path):
    """Dask-backed data goes through ``to_netcdf`` (its writer computes the chunks)."""
    pytest.importorskip("dask")
    ds = xr.Dataset({"a": ("x", np.arange(4.0), {"units": "m"})},
                    coords={"x": ("x", np.arange(4.0), {"units": "s"})}).chunk({"x": 2})
    back = read_netcdf(write_netcdf(ds, tmp_path / "c.nc"))
    assert back["a"].values.tolist() == [0.0, 1.0, 2.0, 3.0]


def test_writing_results_imports_no_dask(tmp_path):
    """The BDFT results made and written as netCDF in a fresh process import neither
    dask.distributed (xarray's scheduler question of ``to_netcdf``, ~0.3 s) nor
    dask.array (xarray's duck-array question of each new Variable, ~0.45 s), nor dask
    itself (its chunked-array question of each new pandas index, ~0.16 s)."""
    import subprocess
    import sys
    code = f"""
import sys
from pilotbdft.analysis.steady.sweep import Setting, to_dataset
from pilotbdft.io.netcdf import combine_settings, write_netcdf
rows = {{0.8: {{"gain_rad_per_mps2": 0.01, "converged": "True"}}}}
from pilotbdft.io.netcdf import with_activations
from pilotbdft.pilot.params import load_pilot
one = to_dataset(Setting(0.5, 0.0, 1.0, 1.0), [0.8], rows, {{0.8: [0.0, 1.0]}}, 4)
muscles = load_pilot().enabled_muscles
ds = combine_settings([with_activations(one, [0.05] * len(muscles), muscles)])
write_netcdf(ds, {str(tmp_path / 'r.nc')!r})
print("dask" in sys.modules, "dask.array" in sys.modules, "distributed" in sys.modules)
"""
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=root, env={**__import__("os").environ, "PYTHONPATH": root})
    assert out.stdout.split() == ["False", "False", "False"], out.stderr


def test_plain_writer_matches_xarray_on_every_kind_it_takes(tmp_path):
    """Text, boolean, integer and float data variables (NaN included), a scalar, text and
    numeric coordinates off the dimensions, a dimension without a coordinate: the plain
    writer's file is xarray's, object by object."""
    from pilotbdft.io.netcdf_plain import write_plain
    ds = xr.Dataset(
        {"g": (("s", "f"), [[0.1, np.nan], [0.3, 0.4]], {"units": "1"}),
         "ok": ("f", [True, False]), "n": ("s", np.array([3, 4], np.int32)),
         "note": ("s", ["first", "second"]), "scalar": ((), 2.5), "free": ("k", [1.0, 2.0, 3.0])},
        coords={"f": ("f", [1.0, 2.0]), "s": ("s", np.array([0, 1], np.int32)),
                "label": ("s", ["a", "bc"]), "kp": ("s", [0.5, 1.0])},
        attrs={"title": "t", "n": 3, "x": 1.5})
    for name in ds.coords:
        ds[name].encoding["_FillValue"] = None
    ds.to_netcdf(tmp_path / "ref.nc", engine="h5netcdf", invalid_netcdf=False)
    assert write_plain(ds, tmp_path / "plain.nc")
    assert _raw(tmp_path / "plain.nc").identical(_raw(tmp_path / "ref.nc"))
    _same_hdf5(tmp_path / "plain.nc", tmp_path / "ref.nc")
