"""Fit (kp, alpha) to a measured BDFT, task by task, with intervals and warnings.

Activations are held fixed during a fit (`a0`: a number or one per muscle; default 0.05
for every muscle). With a0="optimised" the optimiser's a0 is computed at the first
estimate and the fit repeated once with it (one fixed-point step, stated in the output).
Every fit is compared with the stick alone, no pilot (`analysis.identification.null`):
when that null model explains the data as well by AIC, kp and alpha are "not
identifiable from these data" (a warning; fit_estimates.csv: pilot_detected = no).
With fixed a0 and `a0_check` (default), unless the model already fails the adequacy
tests or the null model ("not identifiable"), the data are also fitted under the optimised a0
at the estimate, and the two policies compared by AIC
(`analysis.identification.policies`): the fit warns when the data reject the assumed a0,
or when the other policy, not rejected, puts kp or alpha outside the intervals.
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

from pilotbdft.analysis.identification.fit import NO_PILOT, NOT_IDENTIFIABLE, LinearBDFT, identify
from pilotbdft.analysis.identification.measured import comparison_table
from pilotbdft.analysis.identification.policies import compare_policies
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
from pilotbdft.io.netcdf import write_csv
from pilotbdft.io.provenance import recorded
from pilotbdft.jobs.activations import DEFAULT_A0
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot

__all__ = ["run_fit", "run_design"]


def _fitted_curve(est, lin, runner, f, a0, amplitude, forward):
    """The model's BDFT at the estimate, as a dataset with gain and phase."""
    if forward == "linear":
        G, _ = lin(est.kp, est.alpha, f)
        ds = xr.Dataset({"gain": ("frequency", np.abs(G)), "phase": ("frequency", np.degrees(np.angle(G)))},
                        coords={"frequency": f})
        ds.attrs.update(kp=est.kp, alpha=est.alpha, kv=0.0, pilot=1, amplitude_mps2=np.nan)
        return ds
    return runner.run(Setting(est.kp, 0.0, est.alpha, amplitude, True), f, a0)


def _optimised(pm, out, est):
    """The optimiser's a0 (eq. 59) at the estimate, from the result store."""
    from pilotbdft.jobs._base import open_store
    from pilotbdft.jobs.activations import cached_activations
    return np.asarray(cached_activations(pm, open_store(out), kp=est.kp, kv=0.0, alpha=est.alpha,
                                         method="gradient").a0, float)


def _check_a0(pm, m, est, out, fit):
    """(record, warnings) of the comparison with the optimised-a0 policy at the estimate."""
    try:
        a0o = _optimised(pm, out, est)
        other = identify(pm, m, a0o, linear=LinearBDFT(pm, a0o), **fit)
    except ValueError as exc:   # a model the linearisation cannot take (stated, not hidden)
        return {"evaluated": False, "reason": str(exc)}, [
            f"the activation assumption could not be checked (the fit under optimised a0 "
            f"failed: {exc})"]
    rec, warnings = compare_policies(est, other, ("the assumed a0", "optimised a0"))
    rec.update(evaluated=True, optimised_a0=a0o.tolist())
    return rec, warnings


def _not_identifiable(est):
    """Whether the adequacy tests or the stick-alone null model end the fit."""
    return any(NOT_IDENTIFIABLE in w or w.startswith(NO_PILOT) for w in est.warnings)


def _detected(est):
    """"yes"/"no": the null model's verdict (`analysis.identification.null`); "" if not run."""
    return "" if not est.stick_alone else "yes" if est.stick_alone["pilot_detected"] else "no"


@recorded("run_fit")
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
        `NoiseModel` fields: bounds, grid, gain_sigma, phase_sigma_deg, use_phase, ...),
        and a0_check (default True): with fixed a0, also fit under the optimised a0 and
        compare the policies (module doc).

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
    >>> ds = run_fit(meas, tempfile.mkdtemp(), a0=0.05, forward="nonlinear", a0_check=False)
    >>> bool(abs(float(ds["kp"][0]) - 0.5) < 0.05)
    True
    """
    from pilotbdft.plotting import bode
    a0_check = options.pop("a0_check", True)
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
        fit = dict(forward=forward, amplitude=amplitude, runner=runner, **options)
        est = identify(pm, m, a0v, linear=lin, **fit)
        a0_used, note, policy = a0v, f"fixed {np.unique(a0v).round(4).tolist()}", None
        if not isinstance(a0, str) and a0_check and not _not_identifiable(est):
            policy, extra = _check_a0(pm, m, est, out, fit)
            est.warnings += extra
        if isinstance(a0, str) and a0 == "optimised":
            a0_used = _optimised(pm, out, est)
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
                          "a0_preferred": policy["preferred"] if policy and policy["evaluated"] else "",
                          "pilot_detected": _detected(est),
                          "stick_alone_delta_aic": est.stick_alone["delta_aic"] if est.stick_alone else np.nan,
                          "warnings": " | ".join(est.warnings), "notes": " | ".join(est.notes)})
        full[task] = {**asdict(est), "a0": np.asarray(a0_used).tolist(), "a0_origin": note,
                      "a0_comparison": policy}
        if progress:
            progress(task, est)
    _write(out, rows, estimates, full, curves, meas, bode, [m.label for m in params.enabled_muscles])
    table = pd.DataFrame(estimates).set_index("task")
    return xr.Dataset.from_dataframe(table)


def _write(out, rows, estimates, full, curves, meas, bode, labels):
    units = {"frequency_hz": "Hz", "measured_gain": "rad/(m/s^2)", "model_gain": "rad/(m/s^2)",
             "gain_error_pct": "1", "measured_phase_deg": "deg", "model_phase_deg": "deg",
             "phase_error_deg": "deg"}
    write_csv(pd.DataFrame(rows), out / "fit.csv", units=units)
    write_csv(pd.DataFrame(estimates), out / "fit_estimates.csv", units={
        k: "1" for k in ("kp", "kp_low", "kp_high", "alpha", "alpha_low", "alpha_high",
                         "correlation", "reduced_chi2", "stick_alone_delta_aic")})
    from pilotbdft.io.files import muscle_keyed, write_json
    write_json(out / "fit.json", {**muscle_keyed(json.loads(json.dumps(full, default=float)),
                                                 labels, ("a0", "optimised_a0")),
                                  "units": FIT_UNITS})   # strict; a0 by muscle
    bode(curves, out / "fit.png", title="Model at the fitted (kp, alpha) vs measured BDFT",
         measured=pd.DataFrame({"frequency_hz": meas.frequency_hz, "gain_rad_per_mps2": meas.gain,
                                "phase_deg": meas.phase_deg, "task": meas.task}))


# the unit of every number of fit.json that its key does not name (io.units.key_unit): the
# estimates and their statistics are pure numbers; the nuisance parameters are reported as
# ln gain scale, phase offset (degree) and delay (ms) (analysis.identification.problem)
FIT_UNITS = {**{k: "1" for k in (
    "kp", "alpha", "kp_interval", "alpha_interval", "standard_errors", "correlation",
    "singular_values", "identifiability", "reduced_chi2", "rms_gain_error", "evaluations",
    "weights", "runs_test_p", "chi2", "dof", "chi2_p", "interval_scale", "stick_alone",
    "profile_evaluations", "a0", "optimised_a0", "gain_scale", "ln_gain_scale")},
    "phase_offset": "degree", "delay": "ms"}


@recorded("run_design")
def run_design(out, n, at=(0.5, 1.0), band=(0.5, 12.0), params=None, a0=DEFAULT_A0,
               noise=None) -> dict:
    """Recommend n frequencies for pinning (kp, alpha): D-optimal on the exact sensitivities.

    Parameters
    ----------
    out : path-like
        Output folder: design.json (the set, the expected half-widths, and the Fisher
        information of every candidate) and design.csv (per candidate).
    n : int
        How many frequencies.
    at : tuple of float
        The planning guess (kp, alpha).
    band : tuple of float
        Candidate band (Hz): 40 log-spaced candidates.
    params : PilotParams, optional
        The pilot (default: the bundled one).
    a0 : float or array_like
        Fixed activations.
    noise : NoiseModel, optional
        The stated noise (default `NoiseModel()`).

    Returns
    -------
    dict
        frequencies_hz, expected 95 % half-widths of kp and alpha (relative), and the
        same for n log-spaced frequencies in the band, for comparison.

    Examples
    --------
    >>> import tempfile
    >>> d = run_design(tempfile.mkdtemp(), 3)
    >>> len(d["frequencies_hz"]), d["kp_halfwidth"] <= d["log_spaced"]["kp_halfwidth"]
    (3, True)
    """
    from pilotbdft.analysis.identification.design import (d_optimal, expected_halfwidths,
                                                          fisher_per_frequency)
    from pilotbdft.analysis.identification.fit import NoiseModel
    from pilotbdft.io.files import write_json
    noise = noise or NoiseModel()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params)
    a0v = np.broadcast_to(np.asarray(a0, float), (len(params.enabled_muscles),)).copy()
    cand = np.geomspace(band[0], band[1], 40)
    info = fisher_per_frequency(LinearBDFT(pm, a0v), at[0], at[1], cand, noise)
    pick = d_optimal(info, n)
    even = [int(i) for i in np.unique(np.round(np.linspace(0, cand.size - 1, n)).astype(int))]

    def widths(idx):
        h = expected_halfwidths(info, idx)
        return {"kp_halfwidth": float(h[0]), "alpha_halfwidth_relative": float(np.expm1(h[1]))}
    res = {"frequencies_hz": cand[pick].tolist(), **widths(pick),
           "log_spaced": {"frequencies_hz": cand[even].tolist(), **widths(even)},
           "at": {"kp": at[0], "alpha": at[1]},
           "a0": dict(zip((m.label for m in params.enabled_muscles), a0v.tolist())),
           "noise": {"gain_sigma": noise.gain_sigma, "phase_sigma_deg": noise.phase_sigma_deg,
                     "use_phase": noise.use_phase},
           "criterion": "D-optimal: max det of the summed Fisher information of (kp, ln alpha)",
           "meaning": {"kp_halfwidth": "expected 95 % half-width of kp (absolute)",
                       "alpha_halfwidth_relative": "exp(expected 95 % half-width of ln alpha) - 1",
                       "gain_sigma": "standard deviation of ln gain",
                       "fisher_information": "per candidate: the 2 x 2 Fisher information of "
                                             "(kp, ln alpha), both dimensionless"},
           "units": {"kp_halfwidth": "1", "alpha_halfwidth_relative": "1", "kp": "1",
                     "alpha": "1", "a0": "1", "gain_sigma": "1", "fisher_information": "1"}}
    write_json(out / "design.json", {**res, "candidates_hz": cand.tolist(),
                                     "fisher_information": info.tolist()})
    write_csv(pd.DataFrame({"frequency_hz": cand, "I_kp_kp": info[:, 0, 0],
                            "I_lnalpha_lnalpha": info[:, 1, 1], "I_kp_lnalpha": info[:, 0, 1],
                            "chosen": np.isin(np.arange(cand.size), pick)}),
              out / "design.csv", units={"frequency_hz": "Hz", "I_kp_kp": "1", "I_lnalpha_lnalpha": "1",
                                         "I_kp_lnalpha": "1", "chosen": "1"})
    return res
