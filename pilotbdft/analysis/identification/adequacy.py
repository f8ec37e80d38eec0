"""Model adequacy, stated before any fit: tests of whether residuals at the stated noise
are what a model that explains the data leaves.

* `chi2_test`: the upper tail of the sum of squared weighted residuals against chi^2 with
  n - k degrees of freedom (the stated noise is taken as exact).
* `runs_test`: too few sign runs along frequency (exact Wald-Wolfowitz tail).
* `sign_test`: one sign too often (binomial).

`fit.identify` applies them as stated in its module doc (rules fixed before looking at
any outcome: reduced chi^2 above its 99.9 % quantile, or reduced chi^2 > 1 with a runs or
sign test p below `ADEQUACY_P`, in the gain or the phase series).
"""
from __future__ import annotations

import numpy as np
from scipy import stats

__all__ = ["ADEQUACY_P", "NOT_IDENTIFIABLE", "runs_test", "sign_test", "chi2_test",
           "structure_p"]

# residuals at least the stated noise (reduced chi^2 > 1) whose signs along frequency
# change too rarely or agree too often, p below 0.005
ADEQUACY_P = 0.005
NOT_IDENTIFIABLE = "not identifiable: the model does not explain these data"


def chi2_test(ssr, dof) -> float:
    """Upper-tail p-value of a sum of squared standardised residuals.

    Parameters
    ----------
    ssr : float
        Sum of squared residuals, each divided by its stated noise standard deviation.
    dof : int
        Degrees of freedom (residuals minus fitted parameters).

    Returns
    -------
    float
        P(chi^2_dof >= ssr): small when the residuals are larger than the stated noise.

    Examples
    --------
    >>> round(chi2_test(3.841458820694124, 1), 6)
    0.05
    """
    return float(stats.chi2.sf(ssr, max(int(dof), 1)))


def runs_test(residuals) -> float:
    """One-sided p-value of the Wald-Wolfowitz runs test for too few sign runs.

    Parameters
    ----------
    residuals : array_like
        Residuals in the order that matters (here: by frequency); zeros are dropped.

    Returns
    -------
    float
        P(R <= observed runs) under random signs with the observed counts (exact); 1 when
        every sign is the same or fewer than 2 residuals remain.

    Examples
    --------
    >>> round(runs_test([1, 1, 1, 1, -1, -1, -1, -1]), 4)   # 2 runs of 8: 2 / C(8, 4)
    0.0286
    >>> runs_test([1, -1, 1, -1]) == 1.0
    True
    """
    from math import comb
    s = np.sign(np.asarray(residuals, float))
    s = s[s != 0]
    n1, n2 = int(np.sum(s > 0)), int(np.sum(s < 0))
    if n1 == 0 or n2 == 0:
        return 1.0
    runs = 1 + int(np.sum(s[1:] != s[:-1]))

    def pmf(r):
        k = r // 2
        if r % 2 == 0:
            return 2 * comb(n1 - 1, k - 1) * comb(n2 - 1, k - 1)
        return comb(n1 - 1, k) * comb(n2 - 1, k - 1) + comb(n1 - 1, k - 1) * comb(n2 - 1, k)
    return float(sum(pmf(r) for r in range(2, runs + 1)) / comb(n1 + n2, n1))


def sign_test(residuals) -> float:
    """Two-sided p-value of the sign test: residuals of a model that explains the data are
    as often above as below.

    Parameters
    ----------
    residuals : array_like
        Residuals; zeros are dropped.

    Returns
    -------
    float
        P(a count of one sign at least as lopsided) under signs +-1 with probability 1/2.

    Examples
    --------
    >>> sign_test([1.0] * 12) == 2 * 0.5 ** 12
    True
    """
    s = np.sign(np.asarray(residuals, float))
    s = s[s != 0]
    n, k = s.size, int(max(np.sum(s > 0), np.sum(s < 0)))
    return float(min(1.0, 2 * stats.binom.sf(k - 1, n, 0.5))) if n else 1.0


def structure_p(r) -> float:
    """The smaller of the runs and sign tests' p-values of one residual series.

    Parameters
    ----------
    r : array_like
        Residuals ordered by frequency.

    Returns
    -------
    float
        min(runs_test(r), sign_test(r)); 1 for an empty series.

    Examples
    --------
    >>> structure_p([1.0] * 6) == sign_test([1.0] * 6)
    True
    """
    return min(runs_test(r), sign_test(r)) if np.size(r) else 1.0
