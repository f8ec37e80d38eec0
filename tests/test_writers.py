"""The writer registry: every format round-trips the data and units; a failing writer
leaves no file; a new format is one registration."""
import numpy as np
import pytest
import xarray as xr

from pilotbdft.io import writers
from pilotbdft.io.netcdf import read_csv, read_netcdf


def _result():
    f = np.array([0.8, 2.0, 8.0])
    return xr.Dataset({"gain": ("frequency", np.array([0.012, 0.031, 0.002]), {"units": "rad/(m/s^2)"}),
                       "phase": ("frequency", np.array([175.0, 95.0, 10.0]), {"units": "deg"})},
                      coords={"frequency": ("frequency", f, {"units": "Hz"})})


@pytest.mark.parametrize("suffix", [".nc", ".csv", ".zarr", ".json"])
def test_round_trip(tmp_path, suffix):
    ds = _result()
    path = writers.write(ds, tmp_path / f"r{suffix}")
    if suffix == ".nc":
        back = read_netcdf(path)
    elif suffix == ".zarr":
        back = xr.open_zarr(path).load()
    elif suffix == ".csv":
        frame = read_csv(path)
        np.testing.assert_array_equal(frame["gain"], ds["gain"].values)
        assert frame.attrs["units"]["gain"] == "rad/(m/s^2)"
        return
    else:
        import json
        back = xr.Dataset.from_dict(json.loads(path.read_text()))
    np.testing.assert_array_equal(back["gain"].values, ds["gain"].values)
    assert back["gain"].attrs["units"] == "rad/(m/s^2)"
    assert back["frequency"].attrs["units"] == "Hz"


def test_unknown_suffix_names_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match=r"\.nc"):
        writers.write(_result(), tmp_path / "r.xyz")


def test_a_failing_writer_leaves_no_file(tmp_path):
    ds = _result()
    ds["mystery"] = ("frequency", np.ones(3))     # no unit: the CSV writer refuses
    with pytest.raises(Exception):
        writers.write(ds, tmp_path / "r.csv")
    assert list(tmp_path.iterdir()) == []


def test_a_new_format_is_one_registration(tmp_path):
    seen = {}

    def toy(ds, path):
        path.write_text(";".join(f"{v:g}" for v in ds["gain"].values))
        seen["called"] = True
    writers.register_writer(writers.Writer("toy", ".toy", toy, "semicolon list of gains"))
    try:
        path = writers.write(_result(), tmp_path / "r.toy")
        assert path.read_text() == "0.012;0.031;0.002" and seen
    finally:
        writers._WRITERS.pop(".toy")
