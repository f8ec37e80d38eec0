"""Each task's optimum checked on the nonlinear pilot: the linear BDFT against harmonic
balance (`steady.sweep.SweepRunner`, where a reflex delay is exact) at a small amplitude."""
from __future__ import annotations

import numpy as np

__all__ = ["CHECK_FREQS_HZ", "CHECK_AMPLITUDE", "CHECK_GAIN_TOL", "harmonic_balance_check"]

CHECK_FREQS_HZ = (0.8, 2.0, 4.0)   # below, near and above the pilot's resonance
CHECK_AMPLITUDE = 0.1              # m/s^2: small, where the linear pilot should hold
CHECK_GAIN_TOL = 0.01              # relative; stated before any run, never tuned


def harmonic_balance_check(tp, theta, freqs=CHECK_FREQS_HZ, amplitude=CHECK_AMPLITUDE,
                           runner=None) -> dict:
    """The linear BDFT of the task pilot at theta against harmonic balance.

    Parameters
    ----------
    tp : TaskPilot
        The linear pilot as a function of theta.
    theta : sequence of float
        (kp, kv, c).
    freqs : sequence of float
        Frequencies (Hz).
    amplitude : float
        Lateral acceleration amplitude of the nonlinear sweep (m/s^2).
    runner : SweepRunner, optional
        A runner of `tp.pm` to reuse (its compiled integrator).

    Returns
    -------
    dict
        Plain JSON: both gains (rad/(m/s^2)) and phases (deg), their differences and the
        verdict ("agrees", "differs", or "not evaluated: ..." when a sweep did not converge).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.tasks.cost import TaskPilot, REFERENCE
    >>> rec = harmonic_balance_check(TaskPilot(build_pilot_model()), REFERENCE, freqs=[2.0])
    >>> rec["verdict"]
    'agrees'
    """
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    if len(theta) != 3:
        return {"rule": f"linear gain within {100 * CHECK_GAIN_TOL:g} % of harmonic balance",
                "verdict": "not evaluated: per-group gains exist in the linear pilot only "
                           "(the nonlinear pilot has one global kp, kv)"}
    kp, kv, c = (float(v) for v in theta)
    freqs = [float(f) for f in freqs]
    runner = SweepRunner(tp.pm) if runner is None else runner
    a0 = tp.node(c)["a0"]
    ds = runner.run(Setting(kp, kv, tp.options.alpha, float(amplitude), True), freqs, a0)
    H = tp.curves(theta, freqs)["bdft"]
    g_lin, ph_lin = np.abs(H), np.degrees(np.angle(H))
    g_nl, ph_nl, ok = ds["gain"].values, ds["phase"].values, ds["converged"].values
    rel = g_lin / g_nl - 1.0
    dph = (ph_lin - ph_nl + 180.0) % 360.0 - 180.0
    worst = float(np.max(np.abs(rel)))
    verdict = ("not evaluated: the nonlinear sweep did not converge" if not np.all(ok)
               else "agrees" if worst <= CHECK_GAIN_TOL else "differs")
    return {"rule": f"linear gain within {100 * CHECK_GAIN_TOL:g} % of harmonic balance at "
                    f"{amplitude:g} m/s^2", "amplitude_mps2": float(amplitude),
            "frequencies_hz": freqs, "gain_linear": g_lin.tolist(), "gain_nonlinear": g_nl.tolist(),
            "phase_linear_deg": ph_lin.tolist(), "phase_nonlinear_deg": ph_nl.tolist(),
            "gain_relative_difference": rel.tolist(), "phase_difference_deg": dph.tolist(),
            "max_gain_relative_difference": worst, "verdict": verdict}
