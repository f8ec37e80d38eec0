"""Fit (kp, alpha) to a measured BDFT, task by task, with intervals and warnings.

Activations are held fixed during a fit (`a0`: a number or one per muscle; default 0.05
for every muscle). With a0="optimised" the optimiser's a0 is computed at the first
estimate and the fit repeated once with it (one fixed-point step, stated in the output).
The fitted curve in the outputs is the nonlinear sweep at the estimate (at the
measurement amplitude), unless forward="linear".
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from pilotbdft.analysis.identification.fit import LinearBDFT, identify
from pilotbdft.analysis.identification.measured import comparison_table
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
from pilotbdft.io.netcdf import write_csv
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot

__all__ = ["run_fit", "DEFAULT_A0"]

DEFAULT_A0 = 0.05


def _fitted_curve(est, lin, runner, f, a0, amplitude, forward):
    """The model's BDFT at the estimate, as a dataset with gain and phase."""
    if forward == "linear":
        G, _ = lin(est.kp, est.alpha, f)
        ds = xr.Dataset({"gain": ("frequency", np.abs(G)), "phase": ("frequency", np.degrees(np.angle(G)))},
                        coords={"frequency": f})
        ds.attrs.update(kp=est.kp, alpha=est.alpha, kv=0.0, pilot=1, amplitude_mps2=np.nan)
        return ds
    return runner.run(Setting(est.kp, 0.0, est.alpha, amplitude, True), f, a0)


def run_fit(meas, out, params=None, a0=DEFAULT_A0, forward="auto", amplitude=1.0,
        progress=None, **options) -> xr.Dataset:
    """Identify (kp, alpha) for every task of a measured BDFT.

    Parameters
    ----------
    meas : analysis.identification.measured.Measured
        The measured points (frequency, gain, phase, task label).
    out : path-like
        Output folder: fit_estimates.csv, fit.csv (per frequency), fit.json and fit.png.
    params : PilotParams, optional
        The pilot (default: the bundled one).
    a0 : float, array_like or "optimised"
        Activations held fixed in the fit, or "optimised" (eq. 59 at the estimate).
    forward : {"auto", "linear", "nonlinear"}
        The forward model (`analysis.identification.fit.identify`).
    amplitude : float
        Acceleration amplitude of the measurement (m/s^2).
    progress : object, optional
        Has update(n).
    **options
        Fit and noise settings for `analysis.identification.fit.identify` (`FitOptions`,
        `NoiseModel` fields: bounds, grid, gain_sigma, phase_sigma_deg, use_phase, ...).

    Returns
    -------
    xarray.Dataset
        One entry per task: the estimates, their intervals and the fit's diagnostics.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pilotbdft.analysis.identification.measured import Measured
    >>> from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> truth = SweepRunner(build_pilot_model()).run(Setting(0.5, 0.0, 2.0), [1.0, 2.0, 4.0], np.full(16, 0.05))
    >>> f = truth["frequency"].values
    >>> meas = Measured(f, truth["gain"].values, truth["phase"].values, np.array(["PT"] * f.size))
    >>> ds = run_fit(meas, tempfile.mkdtemp(), a0=0.05, forward="nonlinear")
    >>> bool(abs(float(ds["kp"][0]) - 0.5) < 0.05)
    True
    """
    from pilotbdft.plotting import bode
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params)
    runner = SweepRunner(pm)
    n = len(params.enabled_muscles)
    a0v = np.full(n, DEFAULT_A0) if isinstance(a0, str) else np.broadcast_to(np.asarray(a0, float), (n,)).copy()
    rows, estimates, curves, full = [], [], [], {}
    for task in meas.tasks():
        m = meas.select(task)
        lin = LinearBDFT(pm, a0v)
        est = identify(pm, m, a0v, forward=forward, amplitude=amplitude, runner=runner,
                       linear=lin, **options)
        a0_used, note = a0v, f"fixed {np.unique(a0v).round(4).tolist()}"
        if isinstance(a0, str) and a0 == "optimised":
            from pilotbdft.jobs._base import open_store
            from pilotbdft.jobs.activations import cached_activations
            a0_used = np.asarray(cached_activations(pm, open_store(out), kp=est.kp, kv=0.0,
                                                    alpha=est.alpha, method="gradient").a0, float)
            lin = LinearBDFT(pm, a0_used)
            est = identify(pm, m, a0_used, forward=forward, amplitude=amplitude, runner=runner,
                           linear=lin, **options)
            note = "optimised at the first estimate, then refitted once"
        f = np.unique(m.frequency_hz)
        ds = _fitted_curve(est, lin, runner, f, a0_used, amplitude, forward)
        curves.append(ds)
        rows += [{"task": task, **r} for r in comparison_table(ds, m)]
        estimates.append({"task": task, "kp": est.kp, "kp_low": est.kp_interval[0],
                          "kp_high": est.kp_interval[1], "alpha": est.alpha,
                          "alpha_low": est.alpha_interval[0], "alpha_high": est.alpha_interval[1],
                          "kp_identifiability": est.identifiability["kp"],
                          "alpha_identifiability": est.identifiability["alpha"],
                          "correlation": est.correlation, "reduced_chi2": est.reduced_chi2,
                          "forward_model": est.forward_model, "a0": note,
                          "warnings": " | ".join(est.warnings)})
        full[task] = {**asdict(est), "a0": np.asarray(a0_used).tolist(), "a0_origin": note}
        if progress:
            progress(task, est)
    _write(out, rows, estimates, full, curves, meas, bode)
    table = pd.DataFrame(estimates).set_index("task")
    return xr.Dataset.from_dataframe(table)


def _write(out, rows, estimates, full, curves, meas, bode):
    units = {"frequency_hz": "Hz", "measured_gain": "rad/(m/s^2)", "model_gain": "rad/(m/s^2)",
             "gain_error_pct": "1", "measured_phase_deg": "deg", "model_phase_deg": "deg",
             "phase_error_deg": "deg"}
    write_csv(pd.DataFrame(rows), out / "fit.csv", units=units)
    write_csv(pd.DataFrame(estimates), out / "fit_estimates.csv", units={
        k: "1" for k in ("kp", "kp_low", "kp_high", "alpha", "alpha_low", "alpha_high",
                         "correlation", "reduced_chi2")})
    from pilotbdft.io.files import write_json
    write_json(out / "fit.json", json.loads(json.dumps(full, default=float)))   # strict
    bode(curves, out / "fit.png", title="Model at the fitted (kp, alpha) vs measured BDFT",
         measured=pd.DataFrame({"frequency_hz": meas.frequency_hz, "gain_rad_per_mps2": meas.gain,
                                "phase_deg": meas.phase_deg, "task": meas.task}))
