"""The verdicts against the experiments' qualitative findings, by rules stated before the run.

The claims (the chapter's reading of Venrooij et al. 2011 and the admittance measurements):

* (a) PT has the highest BDFT gain-peak frequency;
* (b) PT has the highest BDFT peak;
* (c) over 0.5-3 Hz the admittance is lowest in PT and highest in FT.

The rules (`RULES`) are fixed here, in code, before any run: a peak is the largest |BDFT|
on the frequency grid, and counts only when it lies strictly inside the grid (else the
claim is "not evaluated"); "highest" means strictly above both other tasks; the admittance
of a task over a band is the mean of log10 |Y| over the grid frequencies in the band.
"""
from __future__ import annotations

import numpy as np

__all__ = ["RULES", "ADMITTANCE_BAND_HZ", "peak", "verdicts"]

ADMITTANCE_BAND_HZ = (0.5, 3.0)
RULES = {
    "a": ("PT has the highest BDFT gain-peak frequency",
          "peak = largest |stick angle / lateral acceleration| on the frequency grid, counted "
          "only strictly inside the grid; holds when PT's peak frequency is strictly above "
          "FT's and RT's"),
    "b": ("PT has the highest BDFT peak",
          "peak as in (a); holds when PT's peak gain is strictly above FT's and RT's"),
    "c": ("over 0.5-3 Hz the admittance is lowest in PT and highest in FT",
          "admittance level = mean of log10 |stick angle / grip force| over the grid "
          "frequencies in [0.5, 3] Hz; holds when PT < RT < FT"),
}


def peak(f_hz, gain) -> tuple:
    """(frequency, gain) of the largest gain, or (nan, nan) when it lies at an end of the grid.

    Parameters
    ----------
    f_hz, gain : array_like
        The grid (Hz) and the gains there.

    Returns
    -------
    tuple
        Peak frequency (Hz) and peak gain.

    Examples
    --------
    >>> peak([1.0, 2.0, 3.0], [0.1, 0.5, 0.2])
    (2.0, 0.5)
    >>> peak([1.0, 2.0, 3.0], [0.1, 0.2, 0.5])
    (nan, nan)
    """
    f, g = np.asarray(f_hz, float), np.asarray(gain, float)
    k = int(np.argmax(g))
    if k == 0 or k == g.size - 1:
        return float("nan"), float("nan")
    return float(f[k]), float(g[k])


def _highest(values, name):
    pt, others = values["position"], [values["force"], values["relax"]]
    if not np.all(np.isfinite([pt, *others])):
        return "not evaluated", f"a {name} lies at an end of the grid"
    return ("holds" if all(pt > o for o in others) else "does not hold"), None


def verdicts(f_hz, curves: dict) -> list:
    """The three verdicts from each task's BDFT and admittance on the grid `f_hz`.

    Parameters
    ----------
    f_hz : array_like
        Frequencies (Hz).
    curves : dict
        task -> {"bdft": complex array, "admittance": complex array}, for the tasks
        "position", "force" and "relax".

    Returns
    -------
    list of dict
        {"claim", "rule", "verdict", "numbers"} for (a), (b), (c).

    Examples
    --------
    >>> f = np.array([0.5, 1.0, 2.0, 4.0])
    >>> mk = lambda g, y: {"bdft": np.array(g), "admittance": np.array(y)}
    >>> out = verdicts(f, {"position": mk([1, 3, 2, 1], [1, 1, 1, 1]),
    ...                    "force": mk([1, 2, 1, 1], [3, 3, 3, 3]),
    ...                    "relax": mk([1, 2, 1, 1], [2, 2, 2, 2])})
    >>> [v["verdict"] for v in out]
    ['does not hold', 'holds', 'holds']
    """
    f = np.asarray(f_hz, float)
    peaks = {t: peak(f, np.abs(c["bdft"])) for t, c in curves.items()}
    out = []
    freq = {t: p[0] for t, p in peaks.items()}
    gain = {t: p[1] for t, p in peaks.items()}
    for key, values, name in (("a", freq, "peak"), ("b", gain, "peak")):
        verdict, why = _highest(values, name)
        numbers = {"peak_frequency_hz" if key == "a" else "peak_gain_rad_per_mps2": values,
                   "grid_hz": [float(f[0]), float(f[-1]), int(f.size)]}
        out.append({"claim": RULES[key][0], "rule": RULES[key][1],
                    "verdict": verdict if why is None else f"{verdict}: {why}", "numbers": numbers})
    band = (f >= ADMITTANCE_BAND_HZ[0]) & (f <= ADMITTANCE_BAND_HZ[1])
    if not band.any():
        verdict, level = "not evaluated: no grid frequency in the band", {}
    else:
        level = {t: float(np.mean(np.log10(np.abs(c["admittance"][band])))) for t, c in curves.items()}
        ok = level["position"] < level["relax"] < level["force"]
        verdict = "holds" if ok else "does not hold"
    out.append({"claim": RULES["c"][0], "rule": RULES["c"][1], "verdict": verdict,
                "numbers": {"mean_log10_admittance_rad_per_N": level,
                            "band_hz": list(ADMITTANCE_BAND_HZ),
                            "grid_points_in_band": int(band.sum())}})
    return out
