"""Stick angle against time from a simulation dataset."""
from __future__ import annotations

from pilotbdft.plotting._common import figure_and_axes, finish

__all__ = ["time_histories"]


def time_histories(ds, path=None, stick_var=None, title="Free response", *, ax=None):
    """Stick angle [rad] over time [s]; ``stick_var`` names the variable (default: the
    first one whose name contains 'stick')."""
    if stick_var is None:
        stick_var = next(k for k in ds.data_vars if "stick" in str(k))
    y = ds[stick_var].values
    y = y[:, 0] if y.ndim > 1 else y
    fig, (a,) = figure_and_axes(ax, figsize=(7, 3.5))
    a.plot(ds["time"].values, y)
    a.set_xlabel("time [s]")
    a.set_ylabel("stick angle [rad]")
    a.set_title(title)
    a.grid(alpha=0.3)
    return finish(fig, path)
