"""The Hill-type muscle law's curves (the chapter's Figure 3-10)."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["muscle_curves"]


def muscle_curves(path=None, *, axes=None):
    """Normalised force against length (a = 1 and passive) and the force-velocity factor."""
    from pilotbdft.physiology import f1, f2, f3
    x = np.linspace(0.4, 1.6, 300)
    v = np.linspace(-1.0, 0.95, 300)
    fig, (a1, a2) = figure_and_axes(axes, 1, 2, figsize=(9, 3.8))
    a1.plot(x, f1(x) * f2(0.0) + f3(x), label="a = 1 (active + passive)")
    a1.plot(x, f3(x), label="a = 0 (passive)")
    a1.set_xlabel("normalised length x = l / l_n [-]")
    a1.set_ylabel("F / f0 at v = 0 [-]")
    a1.legend(fontsize=8)
    a2.plot(v, f2(v))
    a2.set_xlabel("normalised lengthening speed v = l' / v_max [-]")
    a2.set_ylabel("force-velocity factor f2(v) [-]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("Hill-type muscle law, eqs. (37)-(40)")
    return finish(fig, path)
