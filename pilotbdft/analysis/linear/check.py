"""The check every linear answer carries: the linear pilot against harmonic balance of the
nonlinear pilot at a small amplitude (`linear_check`), and the user's line when they differ."""
from __future__ import annotations

import numpy as np

__all__ = ["CHECK_FREQS_HZ", "CHECK_AMPLITUDE", "CHECK_GAIN_TOL", "linear_check", "check_message",
           "compare_with_sweep"]

# The check every linear answer carries: the linear BDFT against harmonic balance at a small
# amplitude. The frequencies span the band below, at and above the pilot's resonance; the
# amplitude is a tenth of the main job's, where the response is within the clip rule's reach.
CHECK_FREQS_HZ = (0.8, 2.0, 4.0)
CHECK_AMPLITUDE = 0.1      # m/s^2
CHECK_GAIN_TOL = 0.01      # relative; stated before any run, never tuned


def _setting_of(lp):
    from pilotbdft.analysis.steady.sweep import Setting
    eq, pm = lp.pm.equations(), lp.pm
    value = lambda name: float(lp.p[eq.param_slices[name]][0]) if name in eq.param_slices else 0.0
    a0 = lp.p[eq.param_slices["a0"]] if pm.muscles else None
    return Setting(value("kp"), value("kv"), value("alpha") if "alpha" in eq.param_slices else 1.0,
                   CHECK_AMPLITUDE, pm.with_pilot), a0


def linear_check(lp, freqs=CHECK_FREQS_HZ, amplitude=CHECK_AMPLITUDE, tol=CHECK_GAIN_TOL) -> dict:
    """The linear pilot's BDFT against the nonlinear pilot's, solved by harmonic balance at
    a small amplitude.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot to check.
    freqs : sequence of float
        Frequencies (Hz).
    amplitude : float
        Acceleration amplitude of the nonlinear sweep (m/s^2).
    tol : float
        Largest relative gain difference for the verdict "agrees".

    Returns
    -------
    dict
        Plain-JSON record: the rule, frequencies, both gains and phases, the differences
        and the verdict ("agrees", "differs", or "not evaluated" with the reason).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.linear.pilot import linear_pilot
    >>> pm = build_pilot_model(with_pilot=False)
    >>> check = linear_check(linear_pilot(pm, pm.equations().param_vector()), freqs=[2.0])
    >>> check["verdict"]
    'agrees'
    """
    import dataclasses
    from pilotbdft.analysis.steady.sweep import SweepRunner
    freqs = [float(f) for f in freqs]
    record = {"rule": f"linear gain within {100 * tol:g} % of harmonic balance at "
                      f"{amplitude:g} m/s^2", "amplitude_mps2": float(amplitude),
              "frequencies_hz": freqs, "units": {"gain": "rad/(m/s^2)", "phase": "deg"}}
    if lp.pm.symbolic_paths:
        return {**record, "verdict": "not evaluated: a model with symbolic data-file quantities"}
    setting, a0 = _setting_of(lp)
    ds = SweepRunner(lp.pm).run(dataclasses.replace(setting, amplitude=float(amplitude)), freqs, a0)
    g_lin, ph_lin = lp.bdft(freqs)
    return {**record, **compare_with_sweep(g_lin, ph_lin, ds, tol)}


def compare_with_sweep(g_lin, ph_lin, ds, tol=CHECK_GAIN_TOL) -> dict:
    """A linear BDFT against a harmonic-balance sweep at the same frequencies: the
    differences and the verdict of the check's rule.

    Parameters
    ----------
    g_lin, ph_lin : array_like
        Linear gain (rad/(m/s^2)) and phase (deg) per frequency.
    ds : xarray.Dataset
        The sweep (`SweepRunner.run`): "gain", "phase" and "converged" per frequency.
    tol : float
        Largest relative gain difference for the verdict "agrees".

    Returns
    -------
    dict
        Both gains and phases, their differences, the largest relative gain difference
        and the verdict ("agrees", "differs" or "not evaluated: ...").

    Examples
    --------
    >>> import xarray as xr
    >>> ds = xr.Dataset({"gain": ("f", [2.0]), "phase": ("f", [10.0]),
    ...                  "converged": ("f", [True])})
    >>> rec = compare_with_sweep(np.array([2.01]), np.array([-350.0]), ds)
    >>> rec["verdict"], rec["phase_difference_deg"]
    ('agrees', [0.0])
    """
    g_lin, ph_lin = np.asarray(g_lin, float), np.asarray(ph_lin, float)
    g_nl, ph_nl, ok = ds["gain"].values, ds["phase"].values, ds["converged"].values
    rel = g_lin / g_nl - 1.0
    dph = (ph_lin - ph_nl + 180.0) % 360.0 - 180.0
    worst = float(np.max(np.abs(rel)))
    verdict = ("not evaluated: the nonlinear sweep did not converge" if not np.all(ok)
               else "agrees" if worst <= tol else "differs")
    return {"gain_linear": g_lin.tolist(), "gain_nonlinear": g_nl.tolist(),
            "phase_linear": ph_lin.tolist(), "phase_nonlinear": ph_nl.tolist(),
            "gain_relative_difference": rel.tolist(), "phase_difference_deg": dph.tolist(),
            "max_gain_relative_difference": worst, "verdict": verdict}


def check_message(check: dict) -> str | None:
    """One line for the user when a check did not agree (None when it did).

    Parameters
    ----------
    check : dict
        A `linear_check` record.

    Returns
    -------
    str or None
        The warning text.

    Examples
    --------
    >>> check_message({"verdict": "agrees"}) is None
    True
    """
    if check.get("verdict") == "agrees":
        return None
    if check.get("verdict") != "differs":
        return f"linear pilot not checked: {check.get('verdict')}"
    rel = np.abs(check["gain_relative_difference"])
    k = int(np.argmax(rel))
    return (f"the linear pilot's gain differs from harmonic balance at "
            f"{check['amplitude_mps2']:g} m/s^2 by {100 * rel[k]:.2g} % at "
            f"{check['frequencies_hz'][k]:g} Hz (rule: {check['rule']})")
