"""BDFT envelope of a pilot population: 5-95 % bands and medians of gain and phase per sex,
with the nominal (default) pilot drawn over them."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import figure_and_axes, finish, hz_axis

__all__ = ["envelope_figure"]

_SEX = {"f": ("C3", "women"), "m": ("C0", "men")}


def envelope_figure(store, path=None, *, ax=None, setting=0, quantiles=(0.05, 0.5, 0.95)):
    """Gain [rad/(m/s²)] and phase [deg] bands over the pilots that finished, for one
    setting of a population store (``jobs.population``): per sex the band between the
    outer quantiles and the median, the nominal pilot dashed. ``ax``: 2 axes to draw into."""
    from pilotbdft.analysis.population.envelopes import envelope
    env = envelope(store, quantiles).isel(setting=setting)
    f = env["frequency"].values
    fig, axes = figure_and_axes(ax, 2, 1, figsize=(7.5, 6.5), sharex=True)
    lo, mid, hi = quantiles
    for sex, (color, name) in _SEX.items():
        n = int(env["n_pilots"].sel(sex=sex))
        if n == 0:
            continue
        for a, var in zip(axes, ("gain", "phase")):
            q = env[var].sel(sex=sex)
            a.fill_between(f, q.sel(quantile=lo), q.sel(quantile=hi), color=color, alpha=0.2, lw=0,
                           label=f"{name}: {lo * 100:g}-{hi * 100:g} % (n = {n})")
            a.plot(f, q.sel(quantile=mid), color=color, lw=1.8, label=f"{name}: median")
    s = store.isel(setting=setting)
    if "nominal_gain" in s and np.isfinite(s["nominal_gain"].values).any():
        axes[0].plot(f, s["nominal_gain"].values, "k--", lw=1.5, label="nominal (default) pilot")
        axes[1].plot(f, s["nominal_phase"].values, "k--", lw=1.5)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("gain [rad/(m/s²)]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("excitation frequency [Hz]")
    for a in axes:
        hz_axis(a, f)
        a.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    n_all = int(env["n_pilots"].sel(sex="all"))
    failed = store.sizes["pilot"] - n_all
    title = (f"BDFT envelope, {n_all} pilots (kp={float(s['setting_kp']):g}, "
             f"α={float(s['setting_alpha']):g}, a0 {store.attrs.get('a0_origin', '?')})")
    axes[0].set_title(title + (f"; {failed} not finished" if failed else ""), fontsize=10)
    return finish(fig, path)
