"""Optimised initial activations per muscle (the chapter's Figure 3-16)."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["activation_bars"]


def activation_bars(results, path=None, *, ax=None, names=None,
                    title="Optimised muscle activations (cost of eq. 59)"):
    """Bars of a0 per muscle, one group per result (objects with ``labels``, ``a0`` and
    ``settings`` with kp and alpha, as ``analysis.activations.optimize.OptimResult``). ``names``:
    anatomical names for the tick labels (default: the labels)."""
    results = list(results)
    labels = list(results[0].labels)
    x = np.arange(len(labels))
    w = 0.8 / max(1, len(results))
    fig, (a,) = figure_and_axes(ax, figsize=(10, 4.2))
    for i, r in enumerate(results):
        s = r.settings
        a.bar(x + i * w - 0.4 + w / 2, r.a0, w, label=f"kp={s['kp']:g}, α={s['alpha']:g}")
    ticks = names or labels
    a.set_xticks(x, [f"{i + 1}\n{t}" for i, t in enumerate(ticks)], fontsize=7)
    a.set_xlabel("muscle (Table 4 number and label)")
    a.set_ylabel("initial activation a0 [-]")
    a.set_ylim(0, max(0.05, 1.1 * max(float(np.max(r.a0)) for r in results)))
    a.set_title(title)
    a.grid(axis="y", alpha=0.3)
    a.legend(fontsize=8)
    return finish(fig, path)
