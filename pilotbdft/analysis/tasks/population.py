"""BDFT envelopes over tasks x sampled pilots, and the PAO margin of each task.

Each sampled pilot (`population.sampling`: anthropometry, joint stiffness and strength
scatter) holds each task's parameters found for the nominal pilot (kp, kv, c; its own
posture solution at c), an assumption: the tasks are not re-optimised per pilot. For
each (task, pilot) the linear pilot gives the BDFT on the curve grid and, closed with the
vehicle of `rpc` (`loop.margins`: L = -P V, stick angle to stick angle), the gain margin
in the PAO band. The envelope of a task is the min, max and quantiles of |BDFT| over its
pilots at each frequency; the design margin is the smallest gain margin over tasks and
pilots, with the task and pilot that set it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["QUANTILES", "pilot_task_curves", "envelope_of", "design_margin"]

QUANTILES = (0.05, 0.5, 0.95)


def pilot_task_curves(tp, theta, f_hz, vehicle) -> dict:
    """|BDFT| on the grid and the loop's margins of one pilot in one task.

    Parameters
    ----------
    tp : TaskPilot
        The pilot as a function of theta.
    theta : sequence of float
        (kp, kv, c).
    f_hz : array_like
        Frequencies (Hz).
    vehicle : Vehicle
        The vehicle of the loop (`vehicle.load_vehicle`).

    Returns
    -------
    dict
        "bdft_gain" (rad/(m/s^2)), "gain_margin" (gearing factor to the boundary; inf if
        none), "band_gain_margin" (in the PAO band) and "stable".

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.tasks.cost import TaskPilot, REFERENCE
    >>> from pilotbdft.vehicle import load_vehicle
    >>> rec = pilot_task_curves(TaskPilot(build_pilot_model()), REFERENCE, [1.0, 2.0],
    ...                         load_vehicle())
    >>> len(rec["bdft_gain"]), rec["gain_margin"] > 0
    (2, True)
    """
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.analysis.loop.margins import CHANNELS, loop_transfer, margins
    sys = tp.system(theta)
    lp = sys.linear_pilot
    inputs = sorted({CHANNELS[o] for o in vehicle.sys.output_labels if o in CHANNELS})
    P = linearize_pilot(tp.pm, lp.p, reduce_to="minimal", inputs=inputs,
                        outputs=["stick_angle"], lp=lp)
    m = margins(loop_transfer(P, vehicle.sys))
    gain = np.abs(tp.curves(theta, f_hz)["bdft"])
    return {"bdft_gain": gain.tolist(), "gain_margin": float(m.gain_margin),
            "band_gain_margin": float(m.band_gain_margin), "stable": bool(m.stable)}


def envelope_of(gains) -> dict:
    """Min, max and `QUANTILES` of |BDFT| over pilots, per frequency.

    Parameters
    ----------
    gains : array_like
        (pilots, frequencies).

    Returns
    -------
    dict
        "min", "max" and "q05", "q50", "q95" lists (rad/(m/s^2)).

    Examples
    --------
    >>> env = envelope_of([[1.0, 2.0], [3.0, 4.0]])
    >>> env["min"], env["max"], env["q50"]
    ([1.0, 2.0], [3.0, 4.0], [2.0, 3.0])
    """
    g = np.asarray(gains, float)
    out = {"min": g.min(axis=0).tolist(), "max": g.max(axis=0).tolist()}
    for q in QUANTILES:
        out[f"q{round(100 * q):02d}"] = np.quantile(g, q, axis=0).tolist()
    return out


def design_margin(margins: dict) -> dict:
    """The smallest gain margin over tasks and pilots, and where.

    Parameters
    ----------
    margins : dict
        task -> list of gain margins, one per pilot.

    Returns
    -------
    dict
        "gain_margin", "task", "pilot" and, per task, its smallest margin and pilot.

    Examples
    --------
    >>> design_margin({"position": [3.0, 2.0], "relax": [4.0, 5.0]})["task"]
    'position'
    """
    per = {t: {"gain_margin": float(np.min(v)), "pilot": int(np.argmin(v))} for t, v in margins.items()}
    task = min(per, key=lambda t: per[t]["gain_margin"])
    return {"gain_margin": per[task]["gain_margin"], "task": task, "pilot": per[task]["pilot"],
            "per_task": per}
