"""The experiment's disturbance as a stated spectrum with its shaping filter.

Two independent stationary disturbances act on the pilot:

* lateral platform acceleration (input `accel_lateral`, m/s^2);
* a small lateral force on the stick's grip (input `grip_force_lateral`, N).

Each is white noise of unit intensity through a Butterworth band-pass of stated order and
band, scaled so the disturbance has the stated RMS. The one-sided power spectral density of
a disturbance is S(f) = 2 |F(j 2 pi f)|^2 (unit^2/Hz), so that its variance is the integral
of S over 0 < f < inf, and a linear output y = G d has the variance

    E[y^2] = int_0^inf |G(j 2 pi f)|^2 S(f) df = trace(C P C^T),

where P solves the Lyapunov equation of the pilot in series with the filter. The band and
the levels are assumptions (see `Disturbance`): Venrooij et al. (ERF 2011, "Measuring
biodynamic feedthrough in helicopters") measured BDFT and admittance with a motion and a
force disturbance separated in frequency, but their signals' spectra were not read.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import control
import numpy as np
import scipy.signal as sig

__all__ = ["Disturbance", "shaping_filter", "spectrum"]


@dataclass(frozen=True)
class Disturbance:
    """The stated disturbance of every task.

    Parameters
    ----------
    band_hz : tuple of float
        Pass band of both disturbances (Hz). Assumption: flat 0.1-10 Hz, the band of the
        chapter's BDFT (0.8-8 Hz) with a decade's margin below and a little above.
    accel_rms : float
        RMS lateral platform acceleration (m/s^2). Assumption: 1 m/s^2, the chapter's
        sweep amplitude.
    force_rms : float
        RMS lateral force on the grip (N). Assumption: 1 N, "small" next to the arm's
        weight (~30 N).
    order : int
        Butterworth order of each band edge.

    Examples
    --------
    >>> Disturbance().band_hz
    (0.1, 10.0)
    """
    band_hz: tuple = (0.1, 10.0)
    accel_rms: float = 1.0
    force_rms: float = 1.0
    order: int = 2

    def to_dict(self) -> dict:
        """Plain-JSON form, with units and the spectrum's definition.

        Returns
        -------
        dict
            The fields and their units.

        Examples
        --------
        >>> Disturbance().to_dict()["accel_rms_mps2"]
        1.0
        """
        d = asdict(self)
        return {"band_hz": list(d["band_hz"]), "accel_rms_mps2": d["accel_rms"],
                "force_rms_N": d["force_rms"], "butterworth_order": d["order"],
                "spectrum": "one-sided PSD S(f) = 2 |F(j 2 pi f)|^2 of white noise of unit "
                            "intensity through a Butterworth band-pass F scaled to the RMS",
                "source": "assumption: band and levels stated, not read from Venrooij et "
                          "al. 2011 (their signals' spectra were not available)"}


def _unit_bandpass(band_hz, order):
    lo, hi = (2 * np.pi * float(f) for f in band_hz)
    b, a = sig.butter(int(order), [lo, hi], btype="bandpass", analog=True)
    A, B, C, D = sig.tf2ss(b, a)
    sys = control.ss(A, B, C, D)
    P = control.lyap(sys.A, sys.B @ sys.B.T)
    h2 = float(np.sqrt(np.trace(sys.C @ P @ sys.C.T)))
    return sys, h2, (b, a)


def shaping_filter(dist: Disturbance) -> control.StateSpace:
    """The filter from two white noises of unit intensity to (acceleration, grip force).

    Parameters
    ----------
    dist : Disturbance
        The stated disturbance.

    Returns
    -------
    control.StateSpace
        Two inputs (white noise), two outputs ("accel_lateral" in m/s^2,
        "grip_force_lateral" in N), strictly proper.

    Examples
    --------
    >>> F = shaping_filter(Disturbance())
    >>> F.noutputs, float(abs(F.D).max())
    (2, 0.0)
    """
    unit, h2, _ = _unit_bandpass(dist.band_hz, dist.order)
    blocks = [control.ss(unit.A, unit.B, unit.C * (rms / h2), unit.D)
              for rms in (dist.accel_rms, dist.force_rms)]
    sys = control.append(*blocks)
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=["noise_accel", "noise_force"],
                      outputs=["accel_lateral", "grip_force_lateral"], name="disturbance")


def spectrum(dist: Disturbance, f_hz) -> np.ndarray:
    """One-sided PSDs of the two disturbances at `f_hz`.

    Parameters
    ----------
    dist : Disturbance
        The stated disturbance.
    f_hz : array_like
        Frequencies (Hz).

    Returns
    -------
    ndarray
        Shape (2, len(f_hz)): acceleration ((m/s^2)^2/Hz) and force (N^2/Hz).

    Examples
    --------
    >>> f = np.geomspace(1e-3, 1e3, 20001)
    >>> S = spectrum(Disturbance(accel_rms=2.0), f)
    >>> round(float(np.sqrt(np.trapezoid(S[0], f))), 3)
    2.0
    """
    _, h2, (b, a) = _unit_bandpass(dist.band_hz, dist.order)
    s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, float))
    H = np.polyval(b, s) / np.polyval(a, s)
    base = 2.0 * np.abs(H) ** 2 / h2 ** 2
    return np.vstack([base * dist.accel_rms ** 2, base * dist.force_rms ** 2])
