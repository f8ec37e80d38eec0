"""PAO gain margin over a pilot population: a histogram (log bins) and the empirical CDF,
with the stability boundary at the nominal gearing (GM = 1) and the base pilot's margin
marked. Input: the per-pilot dataset of `jobs.rpc_population`."""
from __future__ import annotations

import json

import numpy as np
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["population_margins"]


def _log_bins(gm, per_decade=12):
    """Log-spaced bin edges with one edge at GM = 1, so that no bin mixes stable and
    unstable margins; about `per_decade` bins per decade, at least 6 in all."""
    lo, hi = np.log10(min(gm.min(), 0.95)), np.log10(max(gm.max(), 1.05))
    w = min(1.0 / per_decade, (hi - lo) / 6)
    return 10.0 ** (np.arange(np.floor(lo / w), np.ceil(hi / w) + 1) * w)


def population_margins(ds, path=None, *, axes=None):
    """Histogram and ECDF of the evaluated pilots' gain margins (log axis; pilots with no
    finite margin are counted in the title). Red: unstable at the nominal gearing (read
    from the closed-loop eigenvalues, `stable`)."""
    fig, (h, e) = figure_and_axes(axes, 1, 2, figsize=(10, 4))
    ok = ds["status"].values == "ok"
    gm = ds["gain_margin"].values[ok].astype(float)
    stable = ds["stable"].values[ok].astype(bool)
    finite = np.isfinite(gm) & (gm > 0)
    summary = json.loads(ds.attrs.get("summary", "{}"))
    nominal = (summary.get("nominal") or {}).get("gain_margin")
    if finite.any():
        h.hist([gm[finite & stable], gm[finite & ~stable]], bins=_log_bins(gm[finite]), stacked=True,
               color=["C0", "C3"], label=["stable at nominal gearing", "unstable at nominal gearing"])
        x = np.sort(gm[finite])
        n = gm.size   # the ECDF counts every evaluated pilot (infinite margins at the top)
        e.step(np.concatenate([[x[0]], x]), np.arange(x.size + 1) / n, where="post", color="C0",
               label="empirical CDF")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    for a in (h, e):
        a.set_xscale("log")
        a.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        a.xaxis.set_major_formatter(plain)
        a.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        a.axvline(1.0, color="k", ls="--", lw=1, label="GM = 1 (nominal gearing)")
        if nominal is not None:
            a.axvline(nominal, color="C2", lw=1.2, label=f"base pilot, GM {nominal:.3g}")
        a.set_xlabel("gain margin (critical / nominal gearing)")
        a.grid(alpha=0.3, which="both")
    unst = summary.get("unstable", {})
    frac = unst.get("fraction")
    frac_txt = "n/a" if frac is None else (f"{unst['unstable']}/{unst['n']} unstable "
                                           f"({100 * frac:.0f} %, {100 * unst['confidence']:.0f} % CI "
                                           f"{100 * unst['ci_low']:.0f}–{100 * unst['ci_high']:.0f} %)")
    h.set_ylabel("pilots")
    h.yaxis.set_major_locator(MaxNLocator(integer=True))
    e.set_ylabel("fraction of evaluated pilots")
    e.set_ylim(0, 1.02)
    handles, labels = h.get_legend_handles_labels()
    extra = [(a, b) for a, b in zip(*e.get_legend_handles_labels()) if b == "empirical CDF"]
    fig.legend(handles + [a for a, _ in extra], labels + [b for _, b in extra], loc="outside lower center",
               ncol=5, fontsize=7, frameon=False)
    setting = summary.get("setting", {})
    inf_txt = f", {int((~finite).sum())} with no finite margin" if (~finite).any() else ""
    fig.suptitle(f"PAO gain margin over {int(ok.sum())} pilots, kp={setting.get('kp', np.nan):g}, "
                 f"α={setting.get('alpha', np.nan):g}, a0 {summary.get('a0_policy', '?')}\n"
                 f"{ds.attrs.get('vehicle', '')}: {frac_txt}{inf_txt}", fontsize=9)
    return finish(fig, path)
