"""Each task's optimum checked on the nonlinear pilot: the linear BDFT against harmonic
balance (`steady.sweep.SweepRunner`, where a reflex delay is exact) at a small amplitude."""
from __future__ import annotations

import numpy as np

# the rule of every linear answer's check (frequencies below, near and above the pilot's
# resonance; a small amplitude; the gain tolerance stated before any run)
from pilotbdft.analysis.linear.check import (CHECK_AMPLITUDE, CHECK_FREQS_HZ, CHECK_GAIN_TOL,
                                             compare_with_sweep)

__all__ = ["CHECK_FREQS_HZ", "CHECK_AMPLITUDE", "CHECK_GAIN_TOL", "harmonic_balance_check"]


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
        verdict (`linear.check.compare_with_sweep`: "agrees", "differs", or "not
        evaluated: ..." when a sweep did not converge or the gains are per group).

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
    return {"rule": f"linear gain within {100 * CHECK_GAIN_TOL:g} % of harmonic balance at "
                    f"{amplitude:g} m/s^2", "amplitude_mps2": float(amplitude),
            "frequencies_hz": freqs, "units": {"gain": "rad/(m/s^2)", "phase": "deg"},
            **compare_with_sweep(np.abs(H), np.degrees(np.angle(H)), ds, CHECK_GAIN_TOL)}
