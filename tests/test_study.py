"""Measured-BDFT comparison and identification of (kp, alpha)."""
import numpy as np
import pytest

from pilotbdft.analysis.identification.fit import identify
from pilotbdft.analysis.identification.measured import MeasuredDataError, Measured, misfit, read_measured
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
from pilotbdft.pilot.assembly import build_pilot_model

A0 = 0.05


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


@pytest.mark.slow
def test_identify_recovers_known_setting_from_noisy_synthetic_data():
    """Synthetic BDFT from the model at (kp, alpha) = (0.8, 2.5) with fixed a0 and 3 %
    multiplicative noise: identification recovers the setting."""
    pm = build_pilot_model()
    runner = SweepRunner(pm)
    freqs = np.geomspace(0.8, 8, 8)
    truth = runner.run(Setting(0.8, 0.0, 2.5), freqs, np.full(16, A0))
    rng = np.random.default_rng(1)
    meas = Measured(freqs, truth["gain"].values * (1 + 0.03 * rng.standard_normal(freqs.size)),
                    truth["phase"].values, np.array(["synthetic"] * freqs.size))
    res = identify(pm, meas, np.full(16, A0), kp_bounds=(0.0, 1.6), alpha_bounds=(1.0, 5.0),
                   grid=(3, 3), gain_sigma=0.03, phase_sigma_deg=1.0, forward="linear")
    assert abs(res.alpha - 2.5) / 2.5 < 0.15, res.summary()
    assert abs(res.kp - 0.8) < 0.3, res.summary()
    assert res.rms_gain_error < 0.07   # ln units: the former 0.03-decade bound
