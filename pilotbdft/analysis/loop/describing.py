"""Amplitude dependence of the pilot-vehicle loop: the pilot's describing function from
nonlinear sweeps, and the harmonic balance of the closed loop.

The describing function N(A, f) is the first-harmonic stick response per unit lateral
specific force of amplitude A (the nonlinear BDFT: gain and phase of the steady periodic
response, `analysis.steady.sweep.SweepRunner`). With the vehicle's lateral channel V(j w) the
loop at gearing factor k balances its first harmonic when

    1 + k L_A(j w) = 0,    L_A = -N(A, w) V(j w)       (the convention of `analysis.loop.margins`)

so for each amplitude the phase crossing w*(A) (Im L_A = 0, Re L_A < 0) gives the gearing
factor k_A = -1 / Re L_A(w*) at which a periodic oscillation of that amplitude exists.
A limit cycle at gearing k is where k_A(A) = k; it is stable (attracting) where k_A grows
with A (a larger oscillation needs more gain than there is, so it shrinks). Only the
lateral channel is used; N is interpolated linearly in frequency between sweep points.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = ["describing_function", "harmonic_balance", "limit_cycles"]


def describing_function(runner, setting, a0, freqs, amplitudes, progress=None) -> xr.Dataset:
    """N(A, f) from nonlinear sweeps at each lateral amplitude (m/s^2): variables
    `N_real`, `N_imag` (rad/(m/s^2)), `stick_amplitude` (rad), dims (amplitude, frequency)."""
    from dataclasses import replace

    from pilotbdft.analysis.steady.sweep import SweepIO
    amplitudes = np.asarray(amplitudes, float)
    freqs = np.sort(np.asarray(freqs, float))
    N = np.full((amplitudes.size, freqs.size), np.nan, complex)
    for i, A in enumerate(amplitudes):
        ds = runner.run(replace(setting, amplitude=float(A)), freqs, a0, SweepIO(progress=progress))
        g, ph = ds["gain"].values.ravel(), np.radians(ds["phase"].values.ravel())
        N[i] = g * np.exp(1j * ph)
    dims = ("amplitude", "frequency")
    return xr.Dataset(
        {"N_real": (dims, N.real, {"units": "rad/(m/s^2)"}),
         "N_imag": (dims, N.imag, {"units": "rad/(m/s^2)"}),
         "stick_amplitude": (dims, np.abs(N) * amplitudes[:, None], {"units": "rad"})},
        coords={"amplitude": ("amplitude", amplitudes, {"units": "m/s^2"}),
                "frequency": ("frequency", freqs, {"units": "Hz"})})


def harmonic_balance(df: xr.Dataset, V_lateral, fine=2000):
    """Per amplitude: (frequency Hz, gearing factor k_A) of the first-harmonic balance, or
    (nan, nan) where L_A has no negative real crossing in the swept band. `V_lateral(f)`:
    the vehicle's lateral channel, complex (m/s^2)/rad."""
    f = df["frequency"].values
    grid = np.linspace(f[0], f[-1], fine)
    V = np.asarray(V_lateral(grid))
    out = []
    for i in range(df.sizes["amplitude"]):
        N = np.interp(grid, f, df["N_real"].values[i]) + 1j * np.interp(grid, f, df["N_imag"].values[i])
        L = -N * V
        s = np.sign(L.imag)
        idx = [j for j in np.nonzero(s[:-1] * s[1:] < 0)[0] if L.real[j] < 0]
        if not idx:
            out.append((np.nan, np.nan))
            continue
        cands = []
        for j in idx:   # linear interpolation of the crossing
            t = L.imag[j] / (L.imag[j] - L.imag[j + 1])
            Lc = L[j] + t * (L[j + 1] - L[j])
            cands.append((-1.0 / Lc.real, grid[j] + t * (grid[j + 1] - grid[j])))
        k, fc = min(cands)
        out.append((float(fc), float(k)))
    return out


def limit_cycles(df: xr.Dataset, balance, gain):
    """Limit cycles at gearing factor `gain`: list of dicts (lateral specific-force
    amplitude, stick amplitude rad, frequency Hz, stable) where k_A crosses `gain`
    between sweep amplitudes (log-linear interpolation)."""
    A = df["amplitude"].values
    k = np.array([b[1] for b in balance])
    fz = np.array([b[0] for b in balance])
    out = []
    for i in range(A.size - 1):
        if not (np.isfinite(k[i]) and np.isfinite(k[i + 1])):
            continue
        if (k[i] - gain) * (k[i + 1] - gain) <= 0 and k[i] != k[i + 1]:
            t = (gain - k[i]) / (k[i + 1] - k[i])
            amp = float(np.exp(np.log(A[i]) + t * (np.log(A[i + 1]) - np.log(A[i]))))
            stick = df["stick_amplitude"].values
            fc = fz[i] + t * (fz[i + 1] - fz[i])
            j = int(np.argmin(np.abs(df["frequency"].values - fc)))
            th = float(np.exp(np.log(stick[i, j]) + t * (np.log(stick[i + 1, j]) - np.log(stick[i, j]))))
            out.append({"amplitude_mps2": amp, "stick_amplitude_rad": th, "frequency_hz": float(fc),
                        "stable": bool(k[i + 1] > k[i])})
    return out
