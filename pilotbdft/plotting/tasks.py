"""The three tasks' BDFT (stick angle per lateral acceleration) and admittance (stick angle
per grip force), gain and phase, from a `jobs.tasks` document."""
from __future__ import annotations

import numpy as np

from matplotlib.ticker import FuncFormatter, NullFormatter

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["tasks_figure"]

_TICKS = (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50)
_PLAIN = FuncFormatter(lambda v, _: f"{v:g}")
_LABELS = {"position": "PT (position)", "force": "FT (force)", "relax": "RT (relax)"}


def _label(task, rec):
    p = rec["parameters"]
    mean = " (group means)" if len(p.get("gains", {})) > 2 else ""
    alpha = f", alpha={p['alpha']:.3g}" if p.get("alpha", 1.0) != 1.0 else ""
    return (f"{_LABELS.get(task, task)}: kp={p['kp']:.3g}, kv={p['kv']:.3g}{mean}, "
            f"c={p['c']:.3g}{alpha}")


def tasks_figure(doc: dict, path=None, *, ax=None):
    """BDFT and admittance of each task: gains (top) and phases (bottom).

    Parameters
    ----------
    doc : dict
        The tasks.json document (`jobs.tasks.run_tasks`).
    path : path-like, optional
        Where to save the PNG.
    ax : sequence of 4 Axes, optional
        BDFT gain, admittance gain, BDFT phase, admittance phase.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> f = [0.5, 1.0, 2.0]
    >>> rec = {"parameters": {"kp": 1.0, "kv": 0.1, "c": 0.005}, "frequencies_hz": f,
    ...        "bdft": {"gain_rad_per_mps2": [0.01, 0.02, 0.01], "phase_deg": [0, -90, -180]},
    ...        "admittance": {"gain_rad_per_N": [0.001, 0.002, 0.001], "phase_deg": [0, -90, -180]}}
    >>> fig = tasks_figure({"tasks": {"position": rec}})
    >>> len(fig.axes)
    4
    """
    fig, axes = figure_and_axes(ax, 2, 2, figsize=(11.0, 7.0), sharex=True,
                                margins=(0.85, 0.25, 0.6, 0.45, 0.95))
    axes = np.asarray(axes).reshape(2, 2)
    allf = []
    for i, (task, rec) in enumerate(doc["tasks"].items()):
        f = np.asarray(rec["frequencies_hz"], float)
        allf.append(f)
        style = dict(color=f"C{i}", lw=1.8)
        axes[0, 0].loglog(f, rec["bdft"]["gain_rad_per_mps2"], label=_label(task, rec), **style)
        axes[0, 1].loglog(f, rec["admittance"]["gain_rad_per_N"], **style)
        axes[1, 0].semilogx(f, np.unwrap(np.radians(rec["bdft"]["phase_deg"])) * 180 / np.pi, **style)
        axes[1, 1].semilogx(f, np.unwrap(np.radians(rec["admittance"]["phase_deg"])) * 180 / np.pi,
                            **style)
    f = np.concatenate(allf)
    ticks = [t for t in _TICKS if f.min() * 0.95 <= t <= f.max() * 1.05]
    for a in axes.ravel():
        a.set_xscale("log")
        a.set_xticks(ticks)
        a.xaxis.set_major_formatter(_PLAIN)
        a.xaxis.set_minor_formatter(NullFormatter())
        a.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_title("BDFT: stick angle / lateral platform acceleration", fontsize=10)
    axes[0, 1].set_title("admittance: stick angle / lateral grip force", fontsize=10)
    axes[0, 0].set_ylabel("gain [rad/(m/s²)]")
    axes[0, 1].set_ylabel("gain [rad/N]")
    axes[1, 0].set_ylabel("phase [deg]")
    axes[1, 1].set_ylabel("phase [deg]")
    for a in axes[1]:
        a.set_xlabel("frequency [Hz]")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    return finish(fig, path)
