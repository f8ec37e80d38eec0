"""The study job: BDFT for every (kp, alpha) of a grid, resumable through the result store
(units as in jobs.bdft), exported as study.nc, trends.csv, bdft.csv, spectra.csv and an
overlaid Bode plot (study_bode.png)."""
from __future__ import annotations

import csv

import numpy as np
import xarray as xr

from ..analysis.sweep import Setting, trend_numbers
from ..io.files import atomic_path
from ._base import no_progress
from ..io.netcdf import combine_settings, write_netcdf
from .bdft import _plot, export_tables, pilot_setting, prepare_sweeps

__all__ = ["run_study", "TREND_COLUMNS", "TRENDS"]

TRENDS = (("resonance_hz", "Hz", "frequency of the gain peak (parabola in log-frequency)"),
          ("peak_gain", "rad/(m/s^2)", "gain at the interpolated peak"),
          ("low_freq_gain", "rad/(m/s^2)", "gain at 0.8 Hz (interpolated in log-frequency)"),
          ("peak_to_plateau", "1", "peak gain over the gain at the lowest frequency"))
TREND_COLUMNS = ["setting", "kp", "alpha", "kv", "resonance_hz", "peak_gain_rad_per_mps2",
                 "low_freq_gain_rad_per_mps2"]


def run_study(out, freqs, kps, alphas, kv=0.0, amplitude=1.0, a0=None, params=None,
              tol=1e-3, method="gradient", cache=None, progress=no_progress,
              muscles=True) -> xr.Dataset:
    """BDFT over the grid kps x alphas; returns the settings combined (netCDF layout) with
    the trend numbers (resonance_hz, peak_gain, low_freq_gain) as variables over setting.
    `muscles=False`: the passive arm (no a0)."""
    from ..plotting import bode
    from ..pilot.assembly import build_pilot_model
    from ..pilot.params import load_pilot
    pm = build_pilot_model(params if params is not None else load_pilot(), muscles=muscles)
    grid = [(float(k), float(a)) for k in kps for a in alphas]
    freqs, runner, store, a0_store = prepare_sweeps(
        pm, out, cache, a0, [(kp, kv, alpha) for kp, alpha in grid], freqs, method, progress, tol=tol)
    results, trends = [], []
    for kp, alpha in grid:
        s = Setting(kp, kv, alpha, amplitude, True)
        ds = pilot_setting(runner, store, a0_store, s, freqs, a0, method, progress)[0]
        ds.attrs["model"] = "default" if params is None else str(params.path)
        results.append(ds)
        trends.append({"setting": s.label, "kp": kp, "alpha": alpha, "kv": kv, **trend_numbers(ds)})
    folder = store.path.parent
    export_tables(results, folder)
    with atomic_path(folder / "trends.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TREND_COLUMNS)
        for t in trends:
            w.writerow([t["setting"], t["kp"], t["alpha"], t["kv"], repr(t["resonance_hz"]),
                        repr(t["peak_gain"]), repr(t["low_freq_gain"])])
    combined = combine_settings(results)
    for name, unit, long_name in TRENDS:
        combined[name] = ("setting", np.array([t[name] for t in trends]),
                          {"units": unit, "long_name": long_name})
    write_netcdf(combined, folder / "study.nc")
    _plot(bode, folder / "study_bode.png", results, title="BDFT over (kp, alpha)")
    return combined
