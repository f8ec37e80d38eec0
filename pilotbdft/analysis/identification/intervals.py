"""Confidence intervals on the stated noise model: profile likelihood and Wald.

With residuals weighted by the stated noise, chi^2(z) = sum r(z)^2 is -2 ln L + const.
The profile-likelihood interval of coordinate i at level 95 % is

    { t : min_{z_i = t} chi^2(z) - chi^2(z_hat) <= q * scale },   q = chi^2_1(0.95) = 3.841,

(Wilks), found by a bracketing search on sqrt(delta chi^2) from the Wald end point, each
profile point minimised over the other coordinates by Gauss-Newton steps with the exact
Jacobian from the conditional direction of the quadratic approximation. The Wald interval
is z_hat_i +- 1.96 sqrt(scale (J^T J)^-1_ii), J the weighted Jacobian. The noise is the
stated one (no residual-variance rescaling), so exact data give intervals of the width
the stated noise implies, and noise drawn at the stated level gives nominal coverage.

`scale` is 1 unless the chi-square test rejects the stated noise (p < `WIDEN_P`); then
scale = chi^2 / dof (the Birge ratio), which widens the intervals to the scatter the
residuals show, and the fit says so. Intervals are searched within the search range; an
end that reaches a search bound is clipped there and flagged, as a note when that bound
is also a physical limit (kp = 0, delay = 0), else as a warning.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["WIDEN_P", "Q95", "Interval", "wald_halfwidths", "profile_interval"]

WIDEN_P = 0.05                           # chi-square test p below which intervals widen
Q95 = float(stats.chi2.ppf(0.95, 1))     # 3.8415: 95 % of chi^2 with 1 degree of freedom


@dataclass
class Interval:
    """A 95 % interval of one coordinate (in the fitted coordinate, e.g. ln alpha).

    Parameters
    ----------
    low, high : float
        End points.
    clipped : tuple of str
        "lower" and/or "upper" when that end was clipped at the search range.
    evaluations : int
        Forward-model evaluations the search took.

    Examples
    --------
    >>> Interval(0.1, 0.4).clipped
    ()
    """
    low: float
    high: float
    clipped: tuple = ()
    evaluations: int = 0


def wald_halfwidths(J, scale=1.0) -> np.ndarray:
    """95 % Wald half-widths sqrt(q scale diag((J^T J)^-1)) of every coordinate.

    Parameters
    ----------
    J : numpy.ndarray
        Weighted Jacobian (residuals x coordinates).
    scale : float
        Variance factor (1 on the stated noise).

    Returns
    -------
    numpy.ndarray
        Half-widths, in the fitted coordinates.

    Examples
    --------
    >>> wald_halfwidths(np.array([[2.0], [0.0]])).round(4).tolist()   # sigma 1/2
    [0.98]
    """
    cov = scale * np.linalg.pinv(J.T @ J)
    return np.sqrt(Q95 * np.maximum(np.diag(cov), 0.0))


def _inner(prob, z, free, lo, hi, c, steps=4):
    """Minimise chi^2 over the `free` coordinates from z (Gauss-Newton, backtracking)."""
    for _ in range(steps):
        r, J = prob.residuals(z), prob.jacobian(z)
        Jf = J[:, free]
        step = -np.linalg.lstsq(Jf, r, rcond=None)[0]
        pred = c - float(np.sum((r + Jf @ step) ** 2))
        if pred < 1e-3:
            break
        t = 1.0
        while t > 1 / 16:
            zn = z.copy()
            zn[free] = np.clip(z[free] + t * step, lo[free], hi[free])
            cn = prob.cost(zn)
            if cn < c:
                break
            t /= 2
        else:
            break
        done = c - cn < 1e-3
        z, c = zn, cn
        if done:
            break
    return z, c


def profile_interval(prob, z_hat, i, bounds, threshold, guess) -> Interval:
    """Profile-likelihood interval of coordinate i (see module doc).

    Parameters
    ----------
    prob : Problem
        Has residuals(z), jacobian(z), cost(z) and n_residuals.
    z_hat : numpy.ndarray
        The best fit (all coordinates).
    i : int
        The coordinate profiled.
    bounds : tuple of numpy.ndarray
        (lo, hi) search range of every coordinate.
    threshold : float
        Allowed rise of chi^2 (q * scale).
    guess : float
        First step from z_hat_i (the Wald half-width).

    Returns
    -------
    Interval

    Examples
    --------
    A quadratic chi^2 (a linear model, sigma 1): the profile interval is z +- sqrt(q)
    >>> from types import SimpleNamespace as NS
    >>> p = NS(residuals=lambda z: np.array([z[0] - 1.0]), jacobian=lambda z: np.eye(1))
    >>> p.cost = lambda z: float(np.sum(p.residuals(z) ** 2))
    >>> iv = profile_interval(p, np.array([1.0]), 0, (np.array([-9.0]), np.array([9.0])), Q95, 1.0)
    >>> round(iv.low, 4), round(iv.high, 4)
    (-0.96, 2.96)
    """
    lo, hi = bounds
    c0 = prob.cost(z_hat)
    free = np.arange(z_hat.size) != i
    J = prob.jacobian(z_hat)
    H = J.T @ J
    # conditional direction of the quadratic approximation: d z_free / d z_i
    slope = -np.linalg.lstsq(H[np.ix_(free, free)], H[free, i], rcond=None)[0] if free.any() else np.zeros(0)
    target, evals = np.sqrt(threshold), [0]
    guess = guess if np.isfinite(guess) and guess > 0 else 0.1 * (hi[i] - lo[i])

    def profile(t):
        z = z_hat.copy()
        z[i] = t
        z[free] = np.clip(z_hat[free] + (t - z_hat[i]) * slope, lo[free], hi[free])
        c = prob.cost(z)
        if free.any():
            z, c = _inner(prob, z, free, lo, hi, c)
        evals[0] += 1
        return np.sqrt(max(c - c0, 0.0))

    ends, clipped = [], []
    for sign, edge, name in ((-1, lo[i], "lower"), (1, hi[i], "upper")):
        a, sa = z_hat[i], 0.0                    # inside: sqrt(delta) < target
        b, sb = None, None                       # outside: sqrt(delta) >= target
        t = float(np.clip(z_hat[i] + sign * guess, lo[i], hi[i]))
        for _ in range(12):
            if abs(t - a) < 1e-12:               # at the search bound already
                break
            s = profile(t)
            if abs(s - target) < 0.01 * target:
                a = b = t
                break
            if s < target:
                a, sa = t, s
                if t == edge:
                    break
            else:
                b, sb = t, s
            if b is None:                        # extrapolate (sqrt(delta) ~ linear in t)
                step = (a - z_hat[i]) * (target / max(sa, 1e-9) - 1.0) * 1.05 if sa > 0 else 2 * (a - z_hat[i])
                t = float(np.clip(a + np.clip(step, -3 * abs(a - z_hat[i]) - 1e-9,
                                               3 * abs(a - z_hat[i]) + 1e-9), lo[i], hi[i]))
            else:                                # interpolate inside the bracket
                t = a + (b - a) * (target - sa) / (sb - sa)
                if abs(b - a) < 1e-6 * (hi[i] - lo[i]):
                    break
        if b is None:
            ends.append(edge)
            clipped.append(name)
        else:
            ends.append(a if a == b else a + (b - a) * (target - sa) / (sb - sa))
    return Interval(float(ends[0]), float(ends[1]), tuple(clipped), evals[0])
