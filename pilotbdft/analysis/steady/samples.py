"""Samples of one period in harmonic balance: trigonometric interpolation, resampling, the
decay of the harmonics, the output grid of `bdft.SteadyState`, and the orbit's flag."""
from __future__ import annotations

import numpy as np

__all__ = ["flag", "follow_first_harmonic", "harmonic_tail", "harmonics_needed", "output_grid",
           "resample", "trig_eval", "upsample"]


def flag(converged, mult):
    """The orbit's flag from convergence and its Floquet multipliers: "", "not converged",
    "period-doubling" (a real negative multiplier outside the unit circle) or "unstable"."""
    if not converged:
        return "not converged"
    if mult is None or mult.size == 0:
        return ""
    big = mult[np.abs(mult) >= 1.0]
    if big.size == 0:
        return ""
    if np.any((np.abs(big.imag) < 1e-6) & (big.real < 0)):
        return "period-doubling"
    return "unstable"


def follow_first_harmonic(C, z):
    """The samples C (n x N, one period) of a weakly nonlinear correction moved with its
    first harmonic a, multiplied by the complex factor z: each harmonic is turned and
    scaled as the lowest-order product of first harmonics that makes it, a^k for k >= 2,
    |a|^2 a for k = 1 (a correction is at least second order) and |a|^2 for the mean:
    by e^{jk arg z} |z|^k, e^{j arg z} |z|^3 and |z|^2."""
    N = C.shape[1]
    k = np.arange(N // 2 + 1)
    order = np.where(k == 1, 3, np.maximum(k, 2))
    gain = np.abs(z) ** order * np.exp(1j * k * np.angle(z))
    return np.fft.irfft(np.fft.rfft(C, axis=1) * gain[None, :], n=N, axis=1)


# the top harmonics that must all be below harmonic_tol (of the first) for H to suffice
TAIL = 3


def harmonic_tail(X):
    """(largest relative amplitude of the top TAIL retained harmonics, relative amplitudes
    of harmonics 1..H, H) of the samples X (n x N)."""
    N = X.shape[1]
    Xk = np.fft.rfft(X, axis=1) / N
    H = N // 2 - 1
    amp = np.linalg.norm(Xk[:, 1:H + 1], axis=0)
    rel = amp / max(amp[0], 1e-300)
    return float(np.max(rel[max(1, H - TAIL):])), rel, H


def harmonics_needed(rel, tol):
    """The harmonic count whose top TAIL harmonics fall below tol, from the relative
    amplitudes rel of harmonics 1..H of a solution with too few: the first harmonic from
    which on all are below tol, plus TAIL - 1; beyond H, the decay of the last two
    harmonics continued geometrically."""
    above = np.nonzero(rel > tol)[0]
    last = int(above[-1]) + 1 if above.size else 0          # the last harmonic above tol
    if last == rel.size:                                     # all above: extrapolate
        ratio = min(max(rel[-1] / max(rel[-2], 1e-300), 1e-3), 0.9) if rel.size > 1 else 0.5
        last += max(int(np.ceil(np.log(tol / rel[-1]) / np.log(ratio))) - 1, 0)
    return last + TAIL


def trig_eval(Xk, tau):
    """Trigonometric interpolation of rfft coefficients (/N) at cycle times tau."""
    N2 = Xk.shape[1]
    c = Xk.copy()
    c[:, 1:] *= 2
    if N2 > 1:   # drop the Nyquist bin (never solved for)
        c[:, -1] = 0.0
    return np.real(c @ np.exp(2j * np.pi * np.outer(np.arange(N2), tau)))


def resample(X, N):
    """The samples X (n x M, one period) trigonometrically interpolated to N instants."""
    Xk = np.fft.rfft(X, axis=1) / X.shape[1]
    return trig_eval(Xk, np.arange(N) / N)


def upsample(X, M):
    """The samples X (n x N, one period; harmonics 0..N/2 - 1, no Nyquist bin) at M N
    instants, by zero-padding their spectrum (= `resample(X, M N)`, one inverse FFT)."""
    N = X.shape[1]
    if M == 1:
        return X
    Xk = np.zeros((X.shape[0], M * N // 2 + 1), complex)
    Xk[:, :N // 2] = np.fft.rfft(X, axis=1)[:, :N // 2]
    return np.fft.irfft(Xk, n=M * N, axis=1) * M


def output_grid(y, cycles, n):
    """The output over `cycles` periods at tau = 1/n, ..., cycles (SteadyState's grid)."""
    tau = np.arange(1, cycles * n + 1) / n
    yk = np.fft.rfft(y[None, :], axis=1) / y.size
    return tau, trig_eval(yk, tau % 1.0)[0]
