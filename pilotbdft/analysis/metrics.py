"""Trend metrics of a BDFT that do not depend on where the frequency grid falls.

* `interpolated_peak`: the gain maximum refined by a parabola through the three points
  around the largest sample, in (log f, log gain); no peak (NaN) when the largest sample
  is at either end of the grid.
* `phase_crossing`: the frequency where the phase has turned by 90 deg from its
  quasi-static value (the low-frequency phase rounded to a multiple of 180 deg); exact at
  the natural frequency of a second-order system.
* `peak_to_plateau`: peak gain over the gain at a low plateau frequency; for a
  second-order system 1 / (2 zeta sqrt(1 - zeta^2)). Is there a resonance at all?
  (`RESONANCE_RATIO`: at least 3 dB above the plateau.)
* `linear_metrics`: the same of the linear pilot (`linear_pilot.LinearPilot`), on a dense
  grid, with its dominant mode.
* `harmonic_distortion`: amplitude of each harmonic order in % of the fundamental.

`trend_metrics(ds)` takes a sweep Dataset (analysis.steady.sweep.to_dataset) and returns them all;
it replaces the argmax of `sweep.trend_numbers`.
"""
from __future__ import annotations

import numpy as np

__all__ = ["LOW_FREQ_HZ", "RESONANCE_RATIO", "interpolated_peak", "phase_crossing",
           "peak_to_plateau", "gain_at", "PEAK_MAX_RATIO", "harmonic_distortion", "linear_metrics",
           "trend_metrics"]

LOW_FREQ_HZ = 0.8        # stated low frequency: the lowest of the chapter's band (0.8-8 Hz)
RESONANCE_RATIO = 10 ** (3 / 20)   # a resonance is a peak at least 3 dB above the plateau


# a gain peak is located only where the grid's neighbours of the largest sample lie within
# this frequency ratio of it: on a coarser grid the parabola says little about the peak
PEAK_MAX_RATIO = 1.25


def interpolated_peak(freqs, gains, max_ratio=PEAK_MAX_RATIO) -> tuple:
    """(f_peak Hz, gain_peak): parabola in (log f, log g) through the largest sample and
    its neighbours; (nan, nan) when the maximum is at an end of the grid (no interior
    peak), a neighbour is more than `max_ratio` away in frequency (the grid is too coarse
    to locate it) or there are fewer than 3 finite samples."""
    f, g = np.asarray(freqs, float), np.asarray(gains, float)
    ok = np.isfinite(g) & (g > 0) & np.isfinite(f) & (f > 0)
    f, g = f[ok], g[ok]
    order = np.argsort(f)
    f, g = f[order], g[order]
    if f.size < 3:
        return float("nan"), float("nan")
    i = int(np.argmax(g))
    if i == 0 or i == f.size - 1 or max(f[i + 1] / f[i], f[i] / f[i - 1]) > max_ratio:
        return float("nan"), float("nan")
    x, y = np.log(f[i - 1:i + 2]), np.log(g[i - 1:i + 2])
    c2, c1, c0 = np.polyfit(x, y, 2)
    if c2 >= 0:       # flat or inverted: keep the sample
        return float(f[i]), float(g[i])
    xm = float(np.clip(-c1 / (2 * c2), x[0], x[2]))
    return float(np.exp(xm)), float(np.exp(np.polyval([c2, c1, c0], xm)))


def phase_crossing(freqs, phase_deg, turn_deg=-90.0) -> float:
    """First frequency (Hz, log-linear interpolation) where the unwrapped phase has
    turned by `turn_deg` from its quasi-static value; nan if it never does on the grid."""
    f, ph = np.asarray(freqs, float), np.asarray(phase_deg, float)
    ok = np.isfinite(ph) & np.isfinite(f) & (f > 0)
    f, ph = f[ok], ph[ok]
    order = np.argsort(f)
    f, ph = f[order], np.degrees(np.unwrap(np.radians(ph[order])))
    if f.size < 2:
        return float("nan")
    ref = 180.0 * np.round(ph[0] / 180.0)
    d = (ph - ref - turn_deg) * np.sign(-turn_deg)   # > 0 until the crossing
    idx = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0]
    if idx.size == 0:
        return float("nan")
    k = idx[0]
    t = d[k] / (d[k] - d[k + 1])
    return float(np.exp(np.log(f[k]) + t * (np.log(f[k + 1]) - np.log(f[k]))))


def gain_at(freqs, gains, f0) -> float:
    """Gain at f0 by log-log interpolation; nan outside the sampled range."""
    f, g = np.asarray(freqs, float), np.asarray(gains, float)
    ok = np.isfinite(g) & (g > 0)
    f, g = f[ok], g[ok]
    order = np.argsort(f)
    f, g = f[order], g[order]
    if f.size == 0 or f0 < f[0] * (1 - 1e-9) or f0 > f[-1] * (1 + 1e-9):
        return float("nan")
    if f.size == 1:
        return float(g[0])
    return float(np.exp(np.interp(np.log(f0), np.log(f), np.log(g))))


def peak_to_plateau(freqs, gains, plateau_hz=None) -> float:
    """Interpolated peak gain over the gain at `plateau_hz` (default: lowest frequency);
    nan when there is no interior peak."""
    f = np.asarray(freqs, float)
    _, gp = interpolated_peak(f, gains)
    f_low = np.nanmin(f) if plateau_hz is None else plateau_hz
    return float(gp / gain_at(f, gains, f_low))


def harmonic_distortion(orders, amplitudes, max_order=5) -> dict:
    """{k: amplitude at order k in % of the fundamental} for k = 2..max_order, from a
    spectrum with integer orders on its grid (analysis.steady.marching.spectrum); nan if absent."""
    o, a = np.asarray(orders, float), np.asarray(amplitudes, float)

    def at(k):
        hit = np.nonzero(np.isclose(o, k, atol=1e-9))[0]
        return float(a[hit[0]]) if hit.size else float("nan")
    fund = at(1)
    return {k: 100.0 * at(k) / fund if fund > 0 else float("nan") for k in range(2, max_order + 1)}


# ------------------------------------------------------------------- linearised model


def linear_metrics(lp, low_hz=LOW_FREQ_HZ, grid=np.geomspace(0.3, 20.0, 241)) -> dict:
    """All trend metrics of the linear pilot `lp` (`linear_pilot.LinearPilot`) on a dense
    grid: dominant mode (natural frequency, damping), gain peak, 90 deg crossing,
    peak-to-plateau and the gain at `low_hz`."""
    g, ph = lp.bdft(grid)
    fp, gp = interpolated_peak(grid, g)
    fm, zm = lp.dominant_mode()
    return {"mode_hz": fm, "mode_damping": zm, "peak_hz": fp, "peak_gain": gp,
            "phase90_hz": phase_crossing(grid, ph),
            "peak_to_plateau": peak_to_plateau(grid, g, low_hz) if np.isfinite(gp) else float("nan"),
            "low_freq_hz": low_hz, "low_freq_gain": gain_at(grid, g, low_hz)}


def trend_metrics(ds, low_hz=LOW_FREQ_HZ, max_order=3) -> dict:
    """Trend metrics of a swept BDFT Dataset: interpolated peak, 90 deg crossing,
    peak-to-plateau (plateau at the lowest frequency), gain at `low_hz`, and the largest
    harmonic distortion per order (% of fundamental) over frequencies below 1 Hz."""
    f, g, ph = ds["frequency"].values, ds["gain"].values, ds["phase"].values
    fp, gp = interpolated_peak(f, g)
    out = {"peak_hz": fp, "peak_gain": gp, "phase90_hz": phase_crossing(f, ph),
           "peak_to_plateau": peak_to_plateau(f, g) if np.isfinite(gp) else float("nan"),
           "low_freq_hz": low_hz, "low_freq_gain": gain_at(f, g, low_hz)}
    if "spectrum" in ds:
        orders = ds["order"].values
        low = [harmonic_distortion(orders, ds["spectrum"].values[i], max_order)
               for i in np.nonzero(f < 1.0)[0]]
        for k in range(2, max_order + 1):
            vals = [d[k] for d in low if np.isfinite(d[k])]
            out[f"hd{k}_pct_below_1hz"] = float(max(vals)) if vals else float("nan")
    return out
