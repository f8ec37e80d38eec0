"""Bode diagram of the lateral BDFT: gain (rad/(m/s²) and deg/g), phase, and the ratio of
the pilot's gain to the bare stick's (where the pilot adds or removes feedthrough)."""
from __future__ import annotations

import numpy as np
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from pilotbdft.plotting._common import (as_list, figure_and_axes, finish, hz_axis, is_bare,
                                        plain_log_labels, setting_label)

__all__ = ["bode", "DEG_PER_G"]

_PLAIN = FuncFormatter(lambda v, _: f"{v:g}")
G0 = 9.80665                      # m/s^2 per g (standard gravity)
DEG_PER_G = np.degrees(1.0) * G0  # (deg/g) per (rad/(m/s^2))


def bode(datasets, path=None, *, ax=None, measured=None, ratio=True, annotate=True,
         title=None):
    """Overlaid Bode plots of BDFT datasets (a list, or one dataset with a ``setting``
    dimension). Panels: gain (left axis rad/(m/s²), right axis deg/g) with each
    setting's peak annotated; phase [deg]; with ``ratio`` and a bare-stick dataset among
    the inputs, pilot gain / bare-stick gain. ``ax``: 2 or 3 axes to draw into.
    ``measured``: a DataFrame with frequency_hz, gain_rad_per_mps2, phase_deg, task."""
    data = as_list(datasets)
    axis = data[0].attrs.get("axis_title", "Lateral") if data else "Lateral"
    title = title or f"{axis} BDFT: stick angle / {axis.lower()} airframe acceleration"
    bare = next((d for d in data if is_bare(d)), None)
    with_ratio = ratio and bare is not None and any(not is_bare(d) for d in data)
    n = 3 if with_ratio else 2
    # fixed margins (inches): tick labels and axis labels of known size on every side
    fig, axes = figure_and_axes(ax, n, 1, figsize=(7.5, 8.5 if with_ratio else 6.5), sharex=True,
                                margins=(0.8, 0.75, 0.55, 0.3, 0.3))
    g_ax, p_ax = axes[0], axes[1]
    for i, ds in enumerate(data):
        style = dict(color="0.45", ls="--") if is_bare(ds) else dict(color=f"C{i}")
        f, g = ds["frequency"].values, ds["gain"].values
        label = setting_label(ds)
        if annotate and np.isfinite(g).any():
            label += "\n    " + _mark_peak(g_ax, f, g, style["color"])
        g_ax.loglog(f, g, marker="o", ms=3, label=label, **style)
        p_ax.semilogx(f, ds["phase"].values, marker="o", ms=3, **style)
        if "converged" in ds:
            bad = ~ds["converged"].values.astype(bool)
            if bad.any():
                g_ax.loglog(f[bad], g[bad], "rx", ms=8, label="not converged" if i == 0 else None)
        if with_ratio and not is_bare(ds):
            axes[2].semilogx(f, g / np.interp(np.log(f), np.log(bare["frequency"].values),
                                              bare["gain"].values), marker="o", ms=3, **style)
    if measured is not None:
        for task, grp in measured.groupby("task"):
            g_ax.loglog(grp["frequency_hz"], grp["gain_rad_per_mps2"], "k^", ms=5, label=f"measured {task}")
            p_ax.semilogx(grp["frequency_hz"], grp["phase_deg"], "k^", ms=5)
    allf = np.concatenate([d["frequency"].values for d in data])
    for a in axes:
        hz_axis(a, allf)
        a.grid(True, which="both", alpha=0.3)
    sec = g_ax.secondary_yaxis("right", functions=(lambda x: x * DEG_PER_G, lambda x: x / DEG_PER_G))
    for axis in (g_ax.yaxis, sec.yaxis):   # 0.01, not 10^-2 in mathtext (its parser: ~0.15 s)
        plain_log_labels(axis)
    sec.set_ylabel("gain [deg/g]")
    g_ax.set_ylabel("gain [rad/(m/s²)]")
    p_ax.set_ylabel("phase [deg]")
    if with_ratio:
        axes[2].axhline(1.0, color="0.3", lw=0.8)
        axes[2].set_yscale("log")
        axes[2].set_ylabel("pilot / bare-stick gain [-]")
        # labels at 1, 1.5, 2, 3, 5, 7 per decade: a ratio just above 1 still gets one
        axes[2].yaxis.set_major_locator(LogLocator(10, subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0)))
        axes[2].yaxis.set_major_formatter(_PLAIN)
        axes[2].yaxis.set_minor_formatter(NullFormatter())
        axes[2].set_title("pilot / bare stick: above 1 the pilot adds feedthrough, below 1 "
                          "it removes it", fontsize=8)
    axes[-1].set_xlabel("excitation frequency [Hz]")
    g_ax.set_title(title)
    g_ax.legend(fontsize=7.5, loc="lower left")
    return finish(fig, path)


def _mark_peak(ax, f, g, color):
    """Mark the gain peak as the summaries report it (parabola through the largest sample
    and its neighbours in log-log, `analysis.metrics.interpolated_peak`); where that is not
    evaluated, the largest sample, said to be one; return its text for the legend."""
    from pilotbdft.analysis.metrics import interpolated_peak
    fp, gp = interpolated_peak(f, g)
    where = ""
    if not np.isfinite(fp):
        k = int(np.nanargmax(g))
        fp, gp = f[k], g[k]
        where = ("at the band edge " if k in (0, len(g) - 1) else
                 "(largest sample: grid too coarse to locate the peak) ")
    ax.plot(fp, gp, marker="v", ms=9, color=color, mfc="none", mew=1.5)
    return f"peak ▽ {gp:.3g} rad/(m/s²) = {gp * DEG_PER_G:.3g} deg/g {where}at {fp:.2f} Hz"
