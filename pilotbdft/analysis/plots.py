"""Plots a person would rather look at than read: Bode, spectrogram, activations, curves."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullFormatter  # noqa: E402

_HZ = FuncFormatter(lambda v, _: f"{v:g}")


def _hz_axis(ax, f):
    """Log frequency axis with plain tick labels (0.8, 1, 2, ... Hz)."""
    ticks = [t for t in (0.5, 0.8, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20) if f.min() * 0.95 <= t <= f.max() * 1.05]
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(_HZ)
    ax.xaxis.set_minor_formatter(NullFormatter())


def bode(datasets, path, measured=None, title="Lateral BDFT: stick angle / airframe acceleration"):
    """Overlaid Bode magnitude and phase of several BDFT datasets (one per setting)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6.5))
    for ds in datasets:
        bare = not int(ds.attrs.get("pilot", 1))
        style = dict(color="0.55", marker="o", ms=3, ls="--") if bare else dict(marker="o", ms=3)
        f = ds["frequency"].values
        ax1.loglog(f, ds["gain"].values, label=ds.attrs["setting"], **style)
        ax2.semilogx(f, ds["phase"].values, **style)
        bad = ~ds["converged"].values
        if bad.any():
            ax1.loglog(f[bad], ds["gain"].values[bad], "rx", ms=8)
    if measured is not None:
        for label, grp in measured.groupby("task"):
            ax1.loglog(grp["frequency_hz"], grp["gain_rad_per_mps2"], "k^", ms=5, label=f"measured {label}")
            ax2.semilogx(grp["frequency_hz"], grp["phase_deg"], "k^", ms=5)
    allf = np.concatenate([ds["frequency"].values for ds in datasets])
    _hz_axis(ax2, allf)
    ax1.set_ylabel("gain [rad/(m/s²)]")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("excitation frequency [Hz]")
    ax1.set_title(title)
    ax1.grid(True, which="both", alpha=0.3)
    ax2.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def spectrogram(datasets, path, max_order=4.0):
    """Figure 3-20 analog: steady-state stick-angle amplitude at every response frequency
    (harmonic order on the vertical axis) for every excitation frequency."""
    n = len(datasets)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.2), squeeze=False)
    for ax, ds in zip(axes[0], datasets):
        order = ds["order"].values
        keep = order <= max_order
        f = ds["frequency"].values
        amp = ds["spectrum"].values[:, keep]
        with np.errstate(divide="ignore"):
            z = np.log10(np.maximum(amp, 1e-12)).T
        fe = np.sqrt(f[:-1] * f[1:]) if f.size > 1 else f
        fedges = np.concatenate([[f[0] ** 2 / fe[0]], fe, [f[-1] ** 2 / fe[-1]]]) if f.size > 1 else np.array([f[0] * 0.9, f[0] * 1.1])
        o = order[keep]
        d = np.diff(o).mean() if o.size > 1 else 1.0
        oedges = np.concatenate([o - d / 2, [o[-1] + d / 2]])
        vmax = np.nanmax(z)
        mesh = ax.pcolormesh(fedges, oedges, z, shading="flat", cmap="magma",
                             vmin=vmax - 4, vmax=vmax)
        ax.set_xscale("log")
        _hz_axis(ax, f)
        ax.set_xlabel("excitation frequency [Hz]")
        ax.set_ylabel("response frequency / excitation frequency")
        ax.set_title(f"{ds.attrs['setting']}")
        fig.colorbar(mesh, ax=ax, label="log10 amplitude [rad]")
    fig.suptitle("Stick-angle response spectra (harmonics and sub-harmonics)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def activation_bars(results, path):
    """Figure 3-16 analog: optimised a0 per muscle, one bar group per setting."""
    labels = results[0].labels
    x = np.arange(len(labels))
    w = 0.8 / max(1, len(results))
    fig, ax = plt.subplots(figsize=(10, 4))
    for i, r in enumerate(results):
        s = r.settings
        ax.bar(x + i * w - 0.4 + w / 2, r.a0, w, label=f"kp={s['kp']:g}, alpha={s['alpha']:g}")
    ax.set_xticks(x, [f"{i + 1}\n{lab}" for i, lab in enumerate(labels)], fontsize=7)
    ax.set_ylabel("initial activation a0")
    ax.set_title("Optimised muscle activations (cost of eq. 59)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def muscle_curves(path):
    """Figure 3-10 analog: normalised Hill force against length (a = 0, 1) and velocity."""
    from ..physiology import f1, f2, f3
    x = np.linspace(0.4, 1.6, 300)
    v = np.linspace(-1.0, 0.95, 300)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(x, f1(x) * f2(0.0) + f3(x), label="a = 1")
    a1.plot(x, f3(x), label="a = 0 (passive)")
    a1.set_xlabel("normalised length x = l / l_n")
    a1.set_ylabel("F / f0 (v = 0)")
    a1.legend()
    a2.plot(v, f2(v))
    a2.set_xlabel("normalised lengthening speed v = l' / vmax")
    a2.set_ylabel("f2(v)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("Hill-type muscle law, eqs. (37)-(40)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def time_histories(ds, path, stick_var, title="Free response"):
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(ds["time"].values, ds[stick_var].values[:, 0] if ds[stick_var].ndim > 1 else ds[stick_var].values)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("stick angle [rad]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
