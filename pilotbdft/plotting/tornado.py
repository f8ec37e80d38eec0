"""Tornado chart: the parameters that move a result most, ranked by elasticity."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["tornado"]


def tornado(labels, values, path=None, *, ax=None, top=15, title="",
            xlabel="elasticity  d ln(result) / d ln(parameter)  [-]"):
    """Horizontal bars of `values` (one per label), the `top` largest in magnitude, the
    largest at the top; positive bars right (red), negative left (blue), values printed
    at the bar ends. One panel per call; pass `ax` to place it in a larger figure."""
    labels, values = list(labels), np.asarray(values, float)
    ok = np.isfinite(values)
    order = [i for i in np.argsort(-np.abs(np.where(ok, values, 0))) if ok[i]][:top]
    fig, (a,) = figure_and_axes(ax, figsize=(7.5, 0.32 * max(len(order), 4) + 1.2))
    y = np.arange(len(order))[::-1]
    v = values[order]
    a.barh(y, v, color=np.where(v >= 0, "tab:red", "tab:blue"), height=0.7)
    a.set_yticks(y, [labels[i] for i in order], fontsize=8)
    lim = 1.25 * max(float(np.max(np.abs(v))) if v.size else 1.0, 1e-12)
    a.set_xlim(-lim, lim)
    for yy, vv in zip(y, v):
        a.text(vv, yy, f" {vv:+.3f} ", va="center", ha="left" if vv >= 0 else "right", fontsize=7)
    a.axvline(0, color="k", lw=0.8)
    a.set_xlabel(xlabel, fontsize=9)
    a.set_title(title, fontsize=10)
    a.grid(axis="x", alpha=0.3)
    return finish(fig, path)
