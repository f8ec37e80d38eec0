"""Harmonic balance of the pilot-vehicle loop against the excitation amplitude: the gearing
factor k_A at which an oscillation of amplitude A balances, the linear gain margin, and the
limit cycles at the chosen gearings. Input: the dataset of `jobs.rpc_describing`."""
from __future__ import annotations

import json

import numpy as np
from matplotlib.ticker import FuncFormatter

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["balance_gearing"]


def balance_gearing(df, path=None, *, ax=None):
    """k_A against the lateral specific-force amplitude (log axis; the stick amplitude of
    each point as a label), the closed loop's balance gearing where solved (squares), the
    linear gain margin (dashed), each reported gearing (dotted) and its limit cycles (filled:
    stable, open: unstable; stars: solved with the loop closed on every harmonic)."""
    fig, (a,) = figure_and_axes(ax, figsize=(7, 4.2))
    A, k = df["amplitude"].values, df["balance_gearing"].values
    stick = df["balance_stick_amplitude"].values
    a.plot(A, k, "o-", color="C0", label="balance gearing k_A (first harmonic)")
    for x, y, th in zip(A, k, stick):
        if np.isfinite(y):
            a.annotate(f"{th:.2g} rad", (x, y), textcoords="offset points", xytext=(0, 7),
                       ha="center", fontsize=7, color="C0")
    summary = json.loads(df.attrs.get("summary", "{}"))
    closed = [(b["amplitude_mps2"], b["closed_loop"]["gearing_factor"])
              for b in summary.get("balance", []) if b.get("closed_loop")]
    if closed:
        a.plot(*zip(*closed), "s--", color="C3", ms=5, label="balance gearing (loop closed on every harmonic)")
    gm = float(df.attrs.get("linear_gain_margin", np.nan))
    if np.isfinite(gm):
        a.axhline(gm, color="k", ls="--", lw=1, label=f"linear gain margin {gm:.4g}")
    for i, g in enumerate(summary.get("gearings", [])):
        c = f"C{(i + 1) % 10}"
        if g.get("gearing_factor") is None:
            continue
        a.axhline(g["gearing_factor"], color=c, ls=":", lw=1, label=f"gearing x{g['gearing_factor']:.3g}")
        for lc in g["limit_cycles"]:
            a.plot([lc["amplitude_mps2"]], [g["gearing_factor"]], "o", ms=8, color=c,
                   mfc=c if lc["stable"] else "none",
                   label=f"{'stable' if lc['stable'] else 'unstable'} limit cycle, "
                         f"{lc['stick_amplitude_rad']:.2g} rad at {lc['frequency_hz']:.3g} Hz")
        for lc in g.get("closed_loop", []):
            a.plot([lc["amplitude_mps2"]], [g["gearing_factor"]], "*", ms=12, color=c, mec="k", mew=0.5,
                   label=f"closed-loop limit cycle, {lc['stick_amplitude_rad']:.2g} rad at "
                         f"{lc['frequency_hz']:.3g} Hz")
    a.margins(y=0.12)   # room for the stick-amplitude labels above the points
    a.set_xscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    a.xaxis.set_major_formatter(plain)
    if np.nanmax(A) / np.nanmin(A) < 30:   # under a decade and a half: label the minor ticks too
        a.xaxis.set_minor_formatter(plain)
    a.set_xlabel("lateral specific-force amplitude A [m/s²]")
    a.set_ylabel("gearing factor (× nominal gearing)")
    st = summary.get("setting", {})
    a.set_title(f"Harmonic balance, kp={st.get('kp', np.nan):g}, α={st.get('alpha', np.nan):g}, "
                f"a0 {summary.get('a0_origin', '?')}\n{df.attrs.get('vehicle', '')}; "
                "labels: stick amplitude at the balance", fontsize=8)
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=7, loc="best")
    return finish(fig, path)
