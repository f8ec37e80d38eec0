"""Response spectra over excitation frequency (the chapter's Figure 3-20): the steady
stick-angle amplitude at every harmonic order, in dB relative to the fundamental."""
from __future__ import annotations

import numpy as np

from pilotbdft.plotting._common import as_list, figure_and_axes, finish, hz_axis, setting_label

__all__ = ["spectrogram", "relative_db"]


def relative_db(ds, max_order=4.0):
    """(orders, dB array [order, frequency]) of the spectrum relative to the fundamental
    (order 1) at each excitation frequency; -inf where the amplitude is zero."""
    order = ds["order"].values
    keep = order <= max_order + 1e-9
    amp = np.asarray(ds["spectrum"].values, float)[:, keep]
    k1 = int(np.argmin(np.abs(order[keep] - 1.0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20 * np.log10(amp / amp[:, [k1]])
    return order[keep], db.T


def spectrogram(datasets, path=None, *, axes=None, max_order=4.0, dynamic_range_db=60.0):
    """One panel per setting, one shared colour scale: dB relative to the fundamental,
    from -``dynamic_range_db`` to the largest value of any panel (0 dB unless a
    sub-harmonic or harmonic exceeds the fundamental). ``axes``: one per setting."""
    data = as_list(datasets)
    # fixed margins (inches); the colour bar takes its share of the panels' width
    fig, axs = figure_and_axes(axes, 1, len(data), figsize=(4.6 * len(data) + 1.2, 4.2),
                               margins=(0.65, 0.1, 0.55, 0.6, 0.65))
    spectra = [relative_db(ds, max_order) for ds in data]
    top = max(float(np.nanmax(np.where(np.isfinite(z), z, np.nan))) for _, z in spectra)
    top = max(top, 0.0)
    mesh = None
    for ax, ds, (order, z) in zip(axs, data, spectra):
        f = ds["frequency"].values
        mesh = ax.pcolormesh(_edges(f, log=True), _edges(order), np.maximum(z, top - dynamic_range_db),
                             shading="flat", cmap="magma", vmin=top - dynamic_range_db, vmax=top)
        hz_axis(ax, f)
        ax.set_xlabel("excitation frequency [Hz]")
        if ax is axs[0]:
            ax.set_ylabel("harmonic order [-]")
        ax.set_title(setting_label(ds), fontsize=9)
    fig.colorbar(mesh, ax=list(axs), label="stick-angle amplitude [dB re fundamental]")
    fig.suptitle("Stick-angle response spectra (harmonic order = response frequency / "
                 "excitation frequency)", fontsize=10)
    return finish(fig, path)


def _edges(x, log=False):
    """Cell edges around centres x (geometric means on a log axis)."""
    x = np.asarray(x, float)
    if x.size == 1:
        return np.array([x[0] * 0.9, x[0] * 1.1]) if log else np.array([x[0] - 0.5, x[0] + 0.5])
    if log:
        mid = np.sqrt(x[:-1] * x[1:])
        return np.concatenate([[x[0] ** 2 / mid[0]], mid, [x[-1] ** 2 / mid[-1]]])
    mid = 0.5 * (x[:-1] + x[1:])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])
