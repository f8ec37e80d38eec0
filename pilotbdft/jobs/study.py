"""The study job: BDFT for every (kp, alpha) of a grid, resumable through the result store
(units as in jobs.bdft), exported as study.nc, trends.csv, bdft.csv, spectra.csv and an
overlaid Bode plot (study_bode.png)."""
from __future__ import annotations

import csv

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.analysis.steady.sweep import Setting, trend_numbers
from pilotbdft.io.files import atomic_path
from pilotbdft.jobs._base import JobError, Outputs, no_progress
from pilotbdft.jobs.activations import Activations
from pilotbdft.io.netcdf import combine_settings, write_netcdf
from pilotbdft.jobs.bdft import _plot, export_tables, pilot_setting, prepare_sweeps

__all__ = ["run_study", "grid", "TREND_COLUMNS", "TRENDS"]

TRENDS = (("resonance_hz", "Hz", "frequency of the gain peak (parabola in log-frequency)"),
          ("peak_gain", "rad/(m/s^2)", "gain at the interpolated peak"),
          ("low_freq_gain", "rad/(m/s^2)", "gain at 0.8 Hz (interpolated in log-frequency)"),
          ("peak_to_plateau", "1", "peak gain over the gain at the lowest frequency"))
TREND_COLUMNS = ["setting", "kp", "alpha", "kv", "resonance_hz", "peak_gain_rad_per_mps2",
                 "low_freq_gain_rad_per_mps2"]


def grid(kps, alphas, kv=0.0, amplitude=1.0) -> list:
    """A Setting for every (kp, alpha) of kps x alphas (kp outer), numbers as floats.

    Examples
    --------
    >>> [s.label for s in grid([0.5], [1, 5])]
    ['kp=0.5, alpha=1', 'kp=0.5, alpha=5']
    """
    return [Setting(float(k), float(kv), float(a), float(amplitude)) for k in kps for a in alphas]


@recorded("run_study")
def run_study(out, freqs, settings, *, params=None, model=None, sweep=None, activations=None,
              progress=no_progress) -> xr.Dataset:
    """BDFT over a grid of settings with their trends, resumable through the result store.

    Units are keyed as in `jobs.bdft`; writes study.nc, trends.csv, bdft.csv, spectra.csv
    and an overlaid Bode plot (study_bode.png) in the output folder.

    Parameters
    ----------
    out : str, Path or Outputs
        The output folder, or `Outputs` (`plots`; `model_name`, default the data file's
        path, "default" for the bundled pilot).
    freqs : array_like
        Excitation frequencies, Hz.
    settings : sequence of Setting
        The pilot settings, e.g. `grid(kps, alphas, kv, amplitude)`.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    model : ModelOptions, optional
        How the pilot is built (default `ModelOptions()`; ``muscles=False``: the passive
        arm, no a0).
    sweep : SweepOptions, optional
        Solver and tolerances of the sweeps.
    activations : Activations, optional
        a0 of each setting (default: optimised by eq. 59, kept in the result store).
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).

    Returns
    -------
    xarray.Dataset
        The settings combined (netCDF layout) with the trend numbers (resonance_hz,
        peak_gain, low_freq_gain, peak_to_plateau) as variables over setting.

    Examples
    --------
    >>> import tempfile
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = run_study(tempfile.mkdtemp(), [1.0, 2.0], grid([0.5], [1.0]),
    ...                activations=Activations(a0=0.05))
    >>> ds["peak_gain"].dims
    ('setting',)
    """
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    if not all(s.pilot for s in settings):
        raise JobError("study: every setting needs the pilot (the bare stick is `bdft`'s)")
    outputs, act = Outputs.of(out), activations or Activations()
    name = outputs.model_name or ("default" if params is None else str(params.path))
    pm = build_pilot_model(params if params is not None else load_pilot(), model)
    sweeps = prepare_sweeps(pm, outputs.folder, act, settings, freqs, sweep, progress)
    results, trends = [], []
    for s in settings:
        ds = pilot_setting(sweeps, s, act, progress)[0]
        ds.attrs["model"] = name
        results.append(ds)
        trends.append({"setting": s.label, "kp": s.kp, "alpha": s.alpha, "kv": s.kv,
                       **trend_numbers(ds)})
    _write(sweeps.store.path.parent, results, trends, outputs.plots)
    return _combined(results, trends, sweeps.store.path.parent)


def _write(folder, results, trends, plots):
    """bdft.csv, spectra.csv, trends.csv and (with `plots`) study_bode.png."""
    export_tables(results, folder)
    with atomic_path(folder / "trends.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TREND_COLUMNS)
        for t in trends:
            w.writerow([t["setting"], t["kp"], t["alpha"], t["kv"], repr(t["resonance_hz"]),
                        repr(t["peak_gain"]), repr(t["low_freq_gain"])])
    if plots:
        from pilotbdft.plotting import bode
        _plot(bode, folder / "study_bode.png", results, title="BDFT over (kp, alpha)")


def _combined(results, trends, folder):
    """The settings combined with their trends, written as study.nc."""
    combined = combine_settings(results)
    for name, unit, long_name in TRENDS:
        combined[name] = ("setting", np.array([t[name] for t in trends]),
                          {"units": unit, "long_name": long_name})
    write_netcdf(combined, folder / "study.nc")
    return combined
