"""Shared figure plumbing: a Figure or the caller's axes, Hz axes, saving."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogFormatter, NullFormatter

__all__ = ["figure_and_axes", "finish", "hz_axis", "as_list", "setting_label", "DPI",
           "plain_log_labels"]

DPI = 120
_HZ = FuncFormatter(lambda v, _: f"{v:g}")


def figure_and_axes(ax, nrows=1, ncols=1, figsize=(7, 4), margins=None, **kw):
    """(figure, axes array) for the caller's ``ax`` (one Axes or a sequence) or a new Figure.
    The new Figure's layout is constrained, or with ``margins`` fixed: (left, right, bottom,
    top, gap between panels) in inches. A fixed layout draws the figure once instead of
    three times (constrained layout measures every label twice first): the main job's two
    figures took 0.55 s instead of 1.75 s (2026-12-15), for labels whose size the figure
    knows (tests/test_plotting.py checks that they stay inside and apart)."""
    if ax is not None:
        axes = np.atleast_1d(np.asarray(ax, dtype=object)).ravel()
        if axes.size != nrows * ncols:
            raise ValueError(f"this figure needs {nrows * ncols} axes, got {axes.size}")
        return axes[0].figure, axes
    fig = Figure(figsize=figsize, layout=None if margins else "constrained")
    if margins:
        w, h = figsize
        left, right, bottom, top, gap = margins
        panel_h = (h - bottom - top - gap * (nrows - 1)) / nrows
        panel_w = (w - left - right - gap * (ncols - 1)) / ncols
        fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h,
                            top=1 - top / h, hspace=gap / panel_h, wspace=gap / panel_w)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes.ravel()


def finish(fig, path=None):
    """Save the figure when a path is given; return it."""
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=DPI)
    return fig


def hz_axis(ax, f):
    """Log frequency axis with plain tick labels (0.8, 1, 2, ... Hz)."""
    f = np.asarray(f, float)
    ticks = [t for t in (0.3, 0.5, 0.8, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30)
             if np.nanmin(f) * 0.95 <= t <= np.nanmax(f) * 1.05]
    ax.set_xscale("log")
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(_HZ)
    ax.xaxis.set_minor_formatter(NullFormatter())


class _PlainLog(LogFormatter):
    """matplotlib's log-axis labels (the same ticks labelled) as plain numbers, 0.01."""

    def _num_to_string(self, x, vmin, vmax):
        return f"{x:g}"


def plain_log_labels(axis):
    """Label a log axis (an Axis: ``ax.yaxis``) with plain numbers (0.01, 0.1, 1) where
    matplotlib writes 10^-2 in mathtext: the same ticks, and no mathtext parser, whose
    first use costs ~0.15 s of a cold process.

    Parameters
    ----------
    axis : matplotlib.axis.Axis
        An axis on a log scale.

    Returns
    -------
    None

    Examples
    --------
    >>> ax = Figure().subplots()
    >>> ax.set_yscale("log"); plain_log_labels(ax.yaxis)
    >>> ax.yaxis.get_major_formatter()(0.01), ax.yaxis.get_major_formatter()(100.0)
    ('0.01', '100')
    """
    axis.set_major_formatter(_PlainLog(10.0))
    axis.set_minor_formatter(_PlainLog(10.0, labelOnlyBase=False))


def as_list(data):
    """Per-setting datasets from a list of them or one dataset with a ``setting`` dimension."""
    if hasattr(data, "dims") and "setting" in data.dims:
        out = []
        for i in range(data.sizes["setting"]):
            d = data.isel(setting=i)
            d.attrs = {**data.attrs, **{k: d[k].item() for k in ("kp", "kv", "alpha", "pilot")
                                        if k in d.coords}}
            if "amplitude" in d.coords:
                d.attrs["amplitude_mps2"] = d["amplitude"].item()
            if "setting_label" in d.coords:
                d.attrs["setting"] = str(d["setting_label"].item())
            if "a0_origin" in d.coords and str(d["a0_origin"].item()):
                d.attrs["a0_origin"] = str(d["a0_origin"].item())
            out.append(d)
        return out
    return list(data) if isinstance(data, (list, tuple)) else [data]


def is_bare(ds) -> bool:
    return not int(ds.attrs.get("pilot", 1))


def setting_label(ds) -> str:
    """'kp=0.5, alpha=1, A=1 m/s², a0 optimised' from a BDFT dataset's attributes."""
    a = ds.attrs
    amp = a.get("amplitude_mps2")
    amp_txt = f", A={amp:g} m/s²" if amp is not None and np.isfinite(amp) else ""
    if is_bare(ds):
        return f"bare stick{amp_txt}"
    parts = [f"kp={a.get('kp', np.nan):g}", f"α={a.get('alpha', np.nan):g}"]
    if a.get("kv"):
        parts.append(f"kv={a['kv']:g}")
    label = ", ".join(parts) + amp_txt
    if a.get("a0_origin"):
        label += f", a0 {a['a0_origin']}"
    return label
