"""Which frequencies to measure: Fisher information per frequency and a D-optimal set.

At a planning guess (kp, alpha) the exact sensitivities of the linearised BDFT
(`LinearBDFT`, i.e. `analysis.sensitivity.response_sensitivity`) give, per frequency f,
the rows of the weighted Jacobian of the fit's residuals in (kp, ln alpha):

    g_f = d ln|G(f)| / dz / gain_sigma,   p_f = d phase(f) / dz / phase_sigma_deg,

and the frequency's Fisher information I_f = g_f g_f^T + p_f p_f^T (2 x 2; the gain row
only without phase). A set S of distinct frequencies carries I_S = sum over S of I_f; the
D-optimal set of N maximises det I_S (the smallest joint confidence region of kp and
ln alpha). It is found by exhaustive search when there are at most `EXHAUSTIVE` subsets,
else by a greedy start and Fedorov exchanges until no swap raises det I_S. The expected
95 % half-widths are 1.96 sqrt(diag(I_S^-1)) (Wald, at the stated noise, in kp and
ln alpha).
"""
from __future__ import annotations

import itertools
from math import comb

import numpy as np
from scipy import stats

__all__ = ["EXHAUSTIVE", "fisher_per_frequency", "d_optimal", "expected_halfwidths"]

EXHAUSTIVE = 20000
Z95 = float(stats.norm.ppf(0.975))


def fisher_per_frequency(model, kp, alpha, freqs, noise) -> np.ndarray:
    """Fisher information of (kp, ln alpha) carried by each frequency.

    Parameters
    ----------
    model : callable
        (kp, alpha, freqs) -> (G, d ln G / d(kp, ln alpha)), e.g. `LinearBDFT`.
    kp, alpha : float
        The planning guess.
    freqs : array_like
        Candidate frequencies (Hz).
    noise : NoiseModel
        The stated noise (gain_sigma, phase_sigma_deg, use_phase).

    Returns
    -------
    numpy.ndarray
        Shape (n_freqs, 2, 2).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> model = lambda kp, a, f: (None, np.array([[1.0 + 0j, 0j], [0j, 2.0 + 0j]]))
    >>> info = fisher_per_frequency(model, 0, 1, [1, 2], NS(gain_sigma=0.5, use_phase=False))
    >>> info[:, 0, 0].tolist(), info[:, 1, 1].tolist()
    ([4.0, 0.0], [0.0, 16.0])
    """
    _, jac = model(kp, alpha, np.asarray(freqs, float))
    g = np.real(jac) / noise.gain_sigma
    info = g[:, :, None] * g[:, None, :]
    if noise.use_phase:
        p = np.degrees(np.imag(jac)) / noise.phase_sigma_deg
        info = info + p[:, :, None] * p[:, None, :]
    return info


def _logdet(info, idx):
    sign, val = np.linalg.slogdet(info[list(idx)].sum(axis=0))
    return val if sign > 0 else -np.inf


def d_optimal(info, n, exhaustive=EXHAUSTIVE) -> list:
    """Indices of the n distinct frequencies that maximise det of their summed information.

    Parameters
    ----------
    info : numpy.ndarray
        Per-frequency information, shape (n_freqs, k, k).
    n : int
        How many frequencies (1 <= n <= n_freqs).
    exhaustive : int
        Search every subset when there are at most this many; else greedy + exchange.

    Returns
    -------
    list of int
        Sorted indices.

    Examples
    --------
    >>> info = np.array([np.diag([1.0, 0.0]), np.diag([0.0, 1.0]), np.diag([0.6, 0.6])])
    >>> d_optimal(info, 2)
    [0, 1]
    """
    m = info.shape[0]
    if not 1 <= n <= m:
        raise ValueError(f"need 1 <= n <= {m} candidate frequencies, got n = {n}")
    if comb(m, n) <= exhaustive:
        return sorted(max(itertools.combinations(range(m), n), key=lambda s: _logdet(info, s)))
    ridge = 1e-9 * np.trace(info.sum(axis=0)) * np.eye(info.shape[1])
    chosen = []
    for _ in range(n):   # greedy, on a ridge so that the first picks are comparable
        rest = [i for i in range(m) if i not in chosen]
        chosen.append(max(rest, key=lambda i: np.linalg.slogdet(info[chosen + [i]].sum(0) + ridge)[1]))
    best = _logdet(info, chosen)
    improved = True
    while improved:
        improved = False
        for a in list(chosen):
            for b in (i for i in range(m) if i not in chosen):
                trial = [b if c == a else c for c in chosen]
                v = _logdet(info, trial)
                if v > best + 1e-12:
                    chosen, best, improved = trial, v, True
                    break
            if improved:
                break
    return sorted(chosen)


def expected_halfwidths(info, idx) -> np.ndarray:
    """Expected 95 % half-widths (Wald, stated noise) of every coordinate for a set.

    Parameters
    ----------
    info : numpy.ndarray
        Per-frequency information, shape (n_freqs, k, k).
    idx : sequence of int
        The frequencies measured.

    Returns
    -------
    numpy.ndarray
        1.96 sqrt(diag(I_S^-1)); inf where I_S is singular.

    Examples
    --------
    >>> expected_halfwidths(np.array([np.diag([4.0, 1.0])]), [0]).round(3).tolist()
    [0.98, 1.96]
    """
    total = info[list(idx)].sum(axis=0)
    if np.linalg.matrix_rank(total) < total.shape[0]:
        return np.full(total.shape[0], np.inf)
    return Z95 * np.sqrt(np.diag(np.linalg.inv(total)))
