"""Pilot-vehicle coupling margins over a pilot population: the per-pilot verdict and the
distribution statistics (the designer's view of `analysis.loop.margins` over `analysis.population.sampling`).

A pilot's loop is unstable at the nominal gearing when its closed loop 1 + L = 0 (k = 1,
`analysis.loop.margins.closed_loop_poles`) has an eigenvalue in the right half plane; the verdict
is read from those eigenvalues, not from the gain margin. The unstable fraction is over
the pilots that were evaluated (a pilot who cannot reach the grip, or whose linearisation
fails, is counted apart), with a Clopper-Pearson (exact binomial) confidence interval: a
sample of 20 pilots with no unstable one still allows up to 17 % in the population (95 %).

Quantiles treat an infinite gain margin (no gearing destabilises the loop) as larger than
any finite one: a quantile that falls among such pilots is inf, and the critical frequency
of those pilots is undefined (NaN) and left out of its quantiles.
"""
from __future__ import annotations

import numpy as np
import xarray as xr
from scipy import stats

from pilotbdft.analysis.loop.margins import closed_loop_poles, margins

__all__ = ["QUANTILES", "MARGIN_VARIABLES", "pilot_verdict", "unstable_fraction",
           "quantiles_with_inf", "distribution"]

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
# variables whose distribution is summarised -> unit (gearing: the vehicle's unit)
MARGIN_VARIABLES = {"gain_margin": "1", "critical_gearing": None, "critical_frequency": "Hz",
                    "band_gain_margin": "1", "band_critical_frequency": "Hz",
                    "max_real_pole": "1/s"}


def pilot_verdict(L, band_hz=(0.5, 30.0)) -> dict:
    """Margins of one pilot's loop L = -P V and the closed-loop verdict at the nominal
    gearing: `stable` (every eigenvalue of 1 + L = 0 has Re < 0), `band_stable` (none with
    Re > 0 at a frequency in `band_hz`), `max_real_pole` (1/s) and the margins."""
    lam = closed_loop_poles(L, 1.0)
    f = np.abs(lam.imag) / (2 * np.pi)
    in_band = (f >= band_hz[0]) & (f <= band_hz[1])
    m = margins(L, band_hz=band_hz)
    return {"stable": bool(np.all(lam.real < 0)), "band_stable": bool(not np.any(lam.real[in_band] > 0)),
            "max_real_pole": float(lam.real.max()), "gain_margin": m.gain_margin,
            "critical_frequency": m.critical_frequency_hz, "phase_margin": m.phase_margin_deg,
            "band_gain_margin": m.band_gain_margin, "band_critical_frequency": m.band_critical_frequency_hz}


def unstable_fraction(stable, confidence=0.95) -> dict:
    """Fraction of False in `stable` (bool per evaluated pilot) with its Clopper-Pearson
    interval at `confidence`: {n, unstable, fraction, ci_low, ci_high}; fraction and
    interval are NaN when no pilot was evaluated."""
    stable = np.asarray(stable, bool)
    n, k = int(stable.size), int(np.sum(~stable))
    if n == 0:
        return {"n": 0, "unstable": 0, "fraction": float("nan"), "ci_low": float("nan"),
                "ci_high": float("nan"), "confidence": confidence}
    a = 1 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return {"n": n, "unstable": k, "fraction": k / n, "ci_low": lo, "ci_high": hi,
            "confidence": confidence}


def quantiles_with_inf(values, q=QUANTILES) -> np.ndarray:
    """Linear-interpolation quantiles of the non-NaN values, +inf ranking above every
    finite value (a quantile whose neighbours include inf is inf); NaN if none."""
    v = np.sort(np.asarray(values, float)[~np.isnan(np.asarray(values, float))])
    if v.size == 0:
        return np.full(len(q), np.nan)
    pos = np.asarray(q, float) * (v.size - 1)
    lo, hi = np.floor(pos).astype(int), np.ceil(pos).astype(int)
    out = np.empty(len(q))
    for i, (a, b, p) in enumerate(zip(lo, hi, pos)):
        if a == b or np.isinf(v[b]):   # sorted: v[a] = inf implies v[b] = inf
            out[i] = v[b]
        else:
            out[i] = v[a] + (p - a) * (v[b] - v[a])
    return out


def distribution(ds: xr.Dataset, q=QUANTILES, confidence=0.95) -> dict:
    """Summary of a per-pilot margin dataset (dimension `pilot`, a `status` of "ok" for the
    evaluated pilots, the MARGIN_VARIABLES, `stable` and `band_stable`): counts, the
    unstable fractions (all modes and the PAO band) and the quantiles of each margin."""
    ok = np.asarray(ds["status"].values == "ok")
    out = {"n_pilots": int(ds.sizes["pilot"]), "n_evaluated": int(ok.sum()),
           "status_counts": {str(s): int(np.sum(ds["status"].values == s))
                             for s in np.unique(ds["status"].values)},
           "unstable": unstable_fraction(ds["stable"].values[ok].astype(bool), confidence),
           "band_unstable": unstable_fraction(ds["band_stable"].values[ok].astype(bool), confidence),
           "quantiles": list(map(float, q))}
    for name in MARGIN_VARIABLES:
        vals = ds[name].values[ok].astype(float)
        out[name] = {"unit": ds[name].attrs.get("units", ""),
                     "quantiles": quantiles_with_inf(vals, q).tolist(),
                     "min": float(np.nanmin(vals)) if np.any(~np.isnan(vals)) else float("nan"),
                     "max": float(np.nanmax(vals)) if np.any(~np.isnan(vals)) else float("nan"),
                     "n_finite": int(np.sum(np.isfinite(vals)))}
    return out
