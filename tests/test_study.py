"""Measured-BDFT reading and comparison. (Identification of (kp, alpha) from noisy data
is tested in test_identify.py, with intervals that must contain the truth.)"""
import numpy as np
import pytest

from pilotbdft.analysis.identification.measured import MeasuredDataError, Measured, misfit, read_measured


def _write(tmp_path, text):
    p = tmp_path / "m.csv"
    p.write_text(text)
    return p


def test_read_measured_and_errors(tmp_path):
    m = read_measured(_write(tmp_path, "frequency_hz,gain_rad_per_mps2,phase_deg,task\n"
                                       "1,0.01,170,PT\n2,0.02,120,PT\n1,0.005,160,RT\n"))
    assert m.tasks() == ["PT", "RT"] and m.select("PT").gain.tolist() == [0.01, 0.02]
    bad = {"frequency_hz,gain\n1,2\n": "missing column",
           "frequency_hz,gain_rad_per_mps2,phase_deg\n1,abc,3\n": "non-numeric",
           "frequency_hz,gain_rad_per_mps2,phase_deg\n-1,0.1,3\n": "frequency > 0",
           "frequency_hz,gain_rad_per_mps2,phase_deg\n": "no data"}
    for text, msg in bad.items():
        with pytest.raises(MeasuredDataError, match=msg):
            read_measured(_write(tmp_path, text))


def test_misfit_is_zero_on_itself_and_counts_decades():
    import xarray as xr
    f = np.array([1.0, 2.0, 4.0])
    ds = xr.Dataset({"gain": ("frequency", [0.01, 0.02, 0.01]), "phase": ("frequency", [10, 20, 30])},
                    coords={"frequency": f})
    same = Measured(f, ds["gain"].values, ds["phase"].values, np.array(["x"] * 3))
    assert misfit(ds, same) == pytest.approx(0.0, abs=1e-12)
    tenfold = Measured(f, 10 * ds["gain"].values, ds["phase"].values, np.array(["x"] * 3))
    assert misfit(ds, tenfold) == pytest.approx(1.0)
