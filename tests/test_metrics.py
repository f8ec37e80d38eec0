"""Trend metrics against analytic second-order systems and synthetic spectra.

H(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2): the gain peaks at fn sqrt(1 - 2 zeta^2) with
1 / (2 zeta sqrt(1 - zeta^2)) relative to the static gain, and the phase passes -90 deg
exactly at fn. The metrics see only samples on a coarse grid, as a sweep would.
"""
from __future__ import annotations

import numpy as np
import pytest

from pilotbdft.analysis.steady.marching import spectrum
from pilotbdft.analysis.metrics import (gain_at, harmonic_distortion, interpolated_peak,
                                        peak_to_plateau, phase_crossing)


def second_order(f, fn, zeta, sign=1.0):
    s = 2j * np.pi * np.asarray(f, float)
    wn = 2 * np.pi * fn
    H = sign * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)
    return np.abs(H), np.degrees(np.angle(H))


@pytest.mark.parametrize("fn, zeta", [(2.0, 0.05), (2.2, 0.1), (2.2, 0.25), (3.1, 0.35)])
def test_interpolated_peak_on_a_coarse_grid(fn, zeta):
    """20 log-spaced points over 0.8-8 Hz (12.9 % between points, what the grid argmax can
    be off by). The parabola through the top three samples in (log f, log g) must place the
    peak within a quarter step. Its height is within 1 % only where the peak is resolved
    (half-power bandwidth ~2 zeta wider than two grid steps); sharper peaks on coarse grids
    are what the linearised metrics on a dense grid are for."""
    f = np.geomspace(0.8, 8.0, 20)
    g, _ = second_order(f, fn, zeta)
    fp, gp = interpolated_peak(f, g)
    f_exact = fn * np.sqrt(1 - 2 * zeta ** 2)
    g_exact = 1 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    step = f[1] / f[0] - 1
    assert abs(fp / f_exact - 1) < step / 4
    if 2 * zeta > 2 * step:
        assert abs(gp / g_exact - 1) < 0.01
    else:
        assert gp < g_exact   # a sampled-and-fitted peak under-reads, never over-reads here


def test_no_interior_peak_is_nan():
    """A monotone response (overdamped) has no resonance: the largest sample at an end."""
    f = np.geomspace(0.8, 8.0, 20)
    g, _ = second_order(f, 2.0, 1.5)
    assert np.isnan(interpolated_peak(f, g)).all()
    assert np.isnan(peak_to_plateau(f, g))


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("zeta", [0.1, 0.4, 0.9])
def test_phase_crossing_is_the_natural_frequency(zeta, sign):
    """-90 deg from the quasi-static phase (0 or 180 deg: sign = -1 inverts the system)
    at fn, for light and heavy damping; log-linear interpolation on 40 points."""
    f = np.geomspace(0.3, 20.0, 40)
    _, ph = second_order(f, 2.5, zeta, sign)
    assert phase_crossing(f, ph) == pytest.approx(2.5, rel=0.01 if zeta < 0.2 else 0.003)


def test_phase_crossing_absent_is_nan():
    f = np.geomspace(0.3, 1.0, 10)
    _, ph = second_order(f, 2.5, 0.2)
    assert np.isnan(phase_crossing(f, ph))


@pytest.mark.parametrize("zeta", [0.1, 0.25])
def test_peak_to_plateau_second_order(zeta):
    """With the plateau far below fn the ratio tends to 1 / (2 zeta sqrt(1 - zeta^2));
    at a stated plateau frequency it is the exact |H(peak)| / |H(f_plateau)|."""
    f = np.geomspace(0.05, 10.0, 400)
    g, _ = second_order(f, 2.0, zeta)
    exact = 1 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    plateau = second_order([0.8], 2.0, zeta)[0][0]
    assert peak_to_plateau(f, g, 0.8) == pytest.approx(exact / plateau, rel=2e-3)
    assert peak_to_plateau(f, g) == pytest.approx(exact / second_order([0.05], 2.0, zeta)[0][0],
                                                  rel=2e-3)


def test_gain_at_interpolates_and_refuses_extrapolation():
    f = np.array([0.5, 1.0, 2.0])
    g = np.array([1.0, 2.0, 4.0])      # g = 2 f: exact in log-log
    assert gain_at(f, g, 0.8) == pytest.approx(1.6)
    assert np.isnan(gain_at(f, g, 0.4)) and np.isnan(gain_at(f, g, 3.0))


def test_harmonic_distortion_of_a_synthetic_response():
    """y = sin + 0.1 sin(2.) + 0.03 cos(3.) over 4 cycles: orders 2, 3 at 10 % and 3 %,
    order 4 at 0 (the spectrum is the library's analysis.steady.marching.spectrum)."""
    cycles, n = 4, 64
    tau = np.arange(cycles * n) / n
    y = 0.02 + np.sin(2 * np.pi * tau) + 0.1 * np.sin(4 * np.pi * tau) + 0.03 * np.cos(6 * np.pi * tau)
    orders, amp = spectrum(y, cycles)
    hd = harmonic_distortion(orders, amp, 4)
    assert hd[2] == pytest.approx(10.0, abs=1e-9)
    assert hd[3] == pytest.approx(3.0, abs=1e-9)
    assert hd[4] == pytest.approx(0.0, abs=1e-9)


def test_gain_peak_not_evaluated_on_a_grid_too_coarse_to_locate_it():
    """A second-order resonance at 2.4 Hz (zeta 0.1; the analytic gain peak is at
    fn sqrt(1 - 2 zeta^2)): sampled at 1, 2, 4 Hz the parabola would put it at 1.8 Hz, so
    it is not evaluated; on a grid fine enough it is located within 1 %."""
    from pilotbdft.analysis.metrics import interpolated_peak
    fn, z = 2.4, 0.1
    gain = lambda f: 1.0 / np.abs(1 - (f / fn) ** 2 + 2j * z * f / fn)
    coarse = np.array([1.0, 2.0, 4.0])
    assert np.isnan(interpolated_peak(coarse, gain(coarse))[0])
    fine = np.geomspace(0.8, 8.0, 20)
    fp, _ = interpolated_peak(fine, gain(fine))
    assert abs(fp - fn * np.sqrt(1 - 2 * z ** 2)) < 0.01 * fn
