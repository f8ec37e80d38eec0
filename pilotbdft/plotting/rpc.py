"""Pilot-vehicle loop figures: Nyquist and Bode of L = -P V with the margins marked, and the
gain margin against the seat height. Input: the dataset of `jobs.rpc`."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["nyquist", "loop_bode", "seat_height_margins", "margin_map"]

_COLORS = ("C0", "C3", "C2", "C1", "C4", "C5")


def _loop(ds, i):
    return ds["loop_real"].values[i] + 1j * ds["loop_imag"].values[i]


def _gm_text(ds, i):
    gm = float(ds["gain_margin"].values[i])
    fc = float(ds["critical_frequency"].values[i])
    pm = float(ds["phase_margin"].values[i])
    fx = float(ds["crossover_frequency"].values[i]) if "crossover_frequency" in ds else np.nan
    state = "stable" if bool(ds["stable"].values[i]) else "UNSTABLE"
    gm_s = "∞" if not np.isfinite(gm) else f"{gm:.3g}"
    pm_s = "∞" if not np.isfinite(pm) else f"{pm:.0f}° at {fx:.2g} Hz"
    return f"{state}, GM {gm_s} at {fc:.2f} Hz, PM {pm_s}"


def nyquist(ds, path=None, *, ax=None, span=None):
    """Nyquist curves L(j w) (solid w > 0, dotted w < 0) per setting, the critical point -1,
    the unit circle and each gain-margin crossing -1/GM. `span`: half-width of the view
    (default: twice the farthest of -1 and the crossings)."""
    fig, (a,) = figure_and_axes(ax, figsize=(6.4, 7.4))
    far = 1.0
    for i, label in enumerate(ds["setting"].values):
        c = _COLORS[i % len(_COLORS)]
        L = _loop(ds, i)
        a.plot(L.real, L.imag, color=c, lw=1.4, label=f"{label}: {_gm_text(ds, i)}")
        a.plot(L.real, -L.imag, color=c, lw=0.8, ls=":")
        gm = float(ds["gain_margin"].values[i])
        if np.isfinite(gm) and gm > 0:
            a.plot([-1 / gm], [0], "o", mfc="none", color=c, ms=8)
            far = max(far, 1 / gm)
    a.plot([-1], [0], "k+", ms=14, mew=2, label="critical point −1")
    t = np.linspace(0, 2 * np.pi, 200)
    a.plot(np.cos(t), np.sin(t), color="0.6", lw=0.7, ls="--", label="|L| = 1")
    s = span if span is not None else 2.0 * far
    a.set_xlim(-s, s)
    a.set_ylim(-s, s)
    a.set_aspect("equal")
    a.axhline(0, color="0.8", lw=0.6)
    a.axvline(0, color="0.8", lw=0.6)
    a.set_xlabel("Re L(jω)")
    a.set_ylabel("Im L(jω)")
    a.set_title(f"Pilot–vehicle loop L = −P·V ({ds.attrs.get('vehicle', '')})", fontsize=9)
    a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1))
    a.grid(alpha=0.3)
    return finish(fig, path)


def loop_bode(ds, path=None, *, axes=None):
    """|L| and arg L against frequency per setting; circles at the gain-margin boundary
    frequency (where arg L = ±180°), squares at the gain crossover (|L| = 1)."""
    fig, (ag, ap) = figure_and_axes(axes, 2, 1, figsize=(7.5, 6.0), sharex=True)
    f = ds["frequency"].values
    for i, label in enumerate(ds["setting"].values):
        c = _COLORS[i % len(_COLORS)]
        L = _loop(ds, i)
        ag.loglog(f, np.abs(L), color=c, label=f"{label}: {_gm_text(ds, i)}")
        ap.semilogx(f, np.degrees(np.angle(L)), color=c)
        fc, gm = float(ds["critical_frequency"].values[i]), float(ds["gain_margin"].values[i])
        if np.isfinite(gm) and gm > 0 and fc > 0:
            ag.plot([fc], [1 / gm], "o", mfc="none", color=c, ms=8)
            ag.annotate(f"GM {gm:.3g}", (fc, 1 / gm), textcoords="offset points",
                        xytext=(8, -12 - 10 * i), fontsize=7, color=c)
            ap.plot([fc], [180], "o", mfc="none", color=c, ms=8)
        fx = float(ds["crossover_frequency"].values[i])
        if np.isfinite(fx):
            ag.plot([fx], [1.0], "s", mfc="none", color=c, ms=7)
    ag.axhline(1.0, color="k", lw=0.8, ls="--")
    for y in (-180, 180):
        ap.axhline(y, color="k", lw=0.8, ls="--")
    ag.set_ylabel("|L| [-]")
    ap.set_ylabel("arg L [deg]")
    ap.set_yticks([-180, -90, 0, 90, 180])
    ap.set_xlabel("frequency [Hz]")
    ag.set_title("Loop transfer L = −P·V: ○ gain-margin boundary, □ crossover |L| = 1", fontsize=9)
    ag.legend(fontsize=7)
    for a in (ag, ap):
        a.grid(alpha=0.3, which="both")
    return finish(fig, path)


def seat_height_margins(ds, path=None, *, axes=None, nominal=None):
    """Gain margin (log) and critical frequency against the seat height above the roll axis,
    per setting; GM = 1 is the stability boundary at the nominal gearing."""
    fig, (ag, af) = figure_and_axes(axes, 2, 1, figsize=(7.0, 6.0), sharex=True)
    h = ds["seat_height"].values
    for i, label in enumerate(ds["setting"].values):
        c = _COLORS[i % len(_COLORS)]
        ag.semilogy(h, ds["gain_margin_vs_seat_height"].values[i], "o-", color=c, ms=3,
                    label=f"{label}: all modes")
        if "band_gain_margin_vs_seat_height" in ds:
            ag.semilogy(h, ds["band_gain_margin_vs_seat_height"].values[i], "--", color=c,
                        label=f"{label}: modes in 0.5-30 Hz")
        af.plot(h, ds["critical_frequency_vs_seat_height"].values[i], "o-", color=c, ms=3)
        if "band_critical_frequency_vs_seat_height" in ds:
            af.plot(h, ds["band_critical_frequency_vs_seat_height"].values[i], "--", color=c)
    ag.axhline(1.0, color="k", lw=0.9, ls="--", label="boundary at nominal gearing")
    if nominal is not None:
        for a in (ag, af):
            a.axvline(nominal, color="0.5", lw=0.8, ls=":")
        ag.annotate("nominal", (nominal, ag.get_ylim()[0]), textcoords="offset points",
                    xytext=(3, 4), fontsize=7, color="0.4")
    ag.set_ylabel("gain margin [-] (critical / nominal gearing)")
    af.set_ylabel("critical frequency [Hz]")
    af.set_xlabel("height of the pilot's reference point above the roll axis [m]")
    ag.set_title(f"PAO margin against seat height ({ds.attrs.get('vehicle', '')})", fontsize=9)
    ag.legend(fontsize=7)
    for a in (ag, af):
        a.grid(alpha=0.3, which="both")
    return finish(fig, path)


def margin_map(ds, path=None, *, ax=None):
    """Heat map of the gain margin over (kp, alpha) (log colour scale centred on the
    boundary GM = 1, red = unstable at nominal gearing), annotated with each cell's margin
    and critical frequency."""
    from matplotlib.colors import LogNorm
    fig, (a,) = figure_and_axes(ax, figsize=(6.4, 4.8))
    gm = ds["gain_margin"].values
    finite = gm[np.isfinite(gm) & (gm > 0)]
    span = max(1.0, float(np.max(np.abs(np.log10(finite))))) if finite.size else 1.0
    norm = LogNorm(10 ** -span, 10 ** span)
    im = a.imshow(np.where(np.isfinite(gm), gm, 10 ** span), origin="lower", cmap="RdYlGn",
                  norm=norm, aspect="auto")
    kp, alpha = ds["kp"].values, ds["alpha"].values
    a.set_yticks(range(len(kp)), [f"{v:g}" for v in kp])
    a.set_xticks(range(len(alpha)), [f"{v:g}" for v in alpha])
    a.set_ylabel("reflex gain kp [-]")
    a.set_xlabel("stiffness-damping factor α [-]")
    fc = ds["critical_frequency"].values
    for i in range(len(kp)):
        for j in range(len(alpha)):
            txt = "∞" if not np.isfinite(gm[i, j]) else f"{gm[i, j]:.2f}\n{fc[i, j]:.2f} Hz"
            a.text(j, i, txt, ha="center", va="center", fontsize=8)
    fig.colorbar(im, ax=a, label="gain margin (critical / nominal gearing)")
    a.set_title(f"PAO gain margin over (kp, α), {ds.attrs.get('vehicle', '')}\n"
                f"a0: {ds.attrs.get('a0', '')}", fontsize=8)
    return finish(fig, path)
