"""Linear stability of the pilot-vehicle loop (rotorcraft-pilot coupling, PAO).

The loop: stick angle theta -> vehicle V(s) -> specific force at the pilot f -> pilot BDFT
P(s) -> theta. Nothing else closes it, so the coupled system obeys theta = P V theta, i.e.
1 - P V = 0. SIGN CONVENTION: we write it in the standard negative-feedback form with the
loop transfer

    L(s) = -P(s) V(s)          (characteristic equation 1 + k L(s) = 0)

where k scales the control gearing (k = 1: nominal). The critical points are the usual ones:
Nyquist of L encircling -1 clockwise means instability; a real negative L(j w) = -1/k is a
stability boundary at gearing factor k, with a closed-loop pole at s = j w.

* gain margin: the factor by which the gearing may grow (k > 1) before the loop goes
  unstable (inf if never); if the nominal loop is unstable, the factor (< 1) it must shrink
  by. critical gearing = gain margin x nominal gearing; critical frequency = w / 2 pi of the
  boundary. Boundaries come from the phase crossings of L (Im L = 0, Re L < 0) and are
  checked by the closed-loop eigenvalues on each side.
* phase margin: 180 deg + arg L(j w_c) at the gain crossovers |L| = 1 (the smallest in
  magnitude), inf when |L| < 1 everywhere. With the example vehicle the smallest one is at
  the slow hover mode, not in the PAO band: `band_phase_margin_deg` counts only crossovers
  in `band_hz`.
* delay margin: the smallest pure delay tau in the loop, L(s) e^(-s tau), that brings a
  crossover onto -1: tau = phi / w_c with phi the crossover's phase margin taken in
  [0, 2 pi). Only for a loop stable at nominal gearing (NaN otherwise); inf without a
  crossover.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import control
import numpy as np
from scipy.optimize import brentq

from pilotbdft.analysis.linear.statespace import freqresp

__all__ = ["CHANNELS", "Margins", "loop_transfer", "closed_loop_poles", "margins",
           "encirclements", "loop_frequency_response"]

# vehicle output -> pilot input
CHANNELS = {"specific_force_lateral": "accel_lateral", "specific_force_vertical": "accel_vertical"}


@dataclass
class Margins:
    """Stability margins of 1 + k L = 0 (conventions: the module docstring), from `margins`.

    Parameters
    ----------
    stable : bool
        Closed loop stable at nominal gearing.
    gain_margin : float
        Gearing factor to the stability boundary (inf if none; < 1 if unstable).
    phase_margin_deg : float
        Smallest phase margin over all gain crossovers (deg).
    critical_frequency_hz : float
        Frequency of the boundary (Hz).
    crossover_frequency_hz : float
        Frequency of that phase margin's crossover (Hz).
    gain_margin_lower : float
        Gearing factor below 1 where the loop goes unstable (0 if never).
    least_damped_pole : complex
        Closed-loop pole with the largest real part at nominal gearing (1/s).
    open_loop_rhp_poles : int
        Open-loop poles in the right half plane.
    boundaries : list of tuple
        All (gearing factor, frequency Hz) boundaries.
    band_hz : tuple
        The PAO band (Hz).
    band_gain_margin, band_critical_frequency_hz : float
        Gain margin and boundary frequency counting only modes in `band_hz`.
    delay_margin_s : float
        Smallest loop delay that reaches the boundary (s).
    band_phase_margin_deg, band_crossover_frequency_hz, band_delay_margin_s : float
        Phase margin (deg), crossover (Hz) and delay margin (s) over crossovers in `band_hz`.

    Examples
    --------
    >>> m = Margins(stable=True, gain_margin=2.0, phase_margin_deg=30.0,
    ...             critical_frequency_hz=1.5, crossover_frequency_hz=1.0)
    >>> m.gain_margin > 1
    True
    """
    stable: bool
    gain_margin: float
    phase_margin_deg: float
    critical_frequency_hz: float
    crossover_frequency_hz: float
    gain_margin_lower: float = 0.0        # gearing factor below 1 where it goes unstable
    least_damped_pole: complex = complex("nan")
    open_loop_rhp_poles: int = 0
    boundaries: list = field(default_factory=list)   # [(k, frequency Hz)]
    band_hz: tuple = (0.5, 30.0)
    band_gain_margin: float = float("nan")            # the same, counting only modes in band_hz
    band_critical_frequency_hz: float = float("nan")
    delay_margin_s: float = float("nan")
    band_phase_margin_deg: float = float("inf")
    band_crossover_frequency_hz: float = float("nan")
    band_delay_margin_s: float = float("nan")

    @property
    def growth_rate(self) -> float:
        """Real part of the least damped closed-loop pole at nominal gearing, 1/s."""
        return float(self.least_damped_pole.real)

    def to_dict(self) -> dict:
        """Plain-JSON form (complex numbers split)."""
        d = asdict(self)
        d["least_damped_pole"] = [self.least_damped_pole.real, self.least_damped_pole.imag]
        return d


def loop_transfer(pilot: control.StateSpace, vehicle: control.StateSpace) -> control.StateSpace:
    """L = -P V from stick angle to stick angle.

    Parameters
    ----------
    pilot : control.StateSpace
        With the inputs named in CHANNELS for every vehicle output used, and the output
        `stick_angle`.
    vehicle : control.StateSpace
        From `stick_angle` to specific-force outputs named as in CHANNELS.

    Returns
    -------
    control.StateSpace
        The SISO loop transfer.

    Examples
    --------
    >>> import control
    >>> P = control.ss(control.tf([-1.0], [1, 1, 100]))
    >>> P = control.ss(P.A, P.B, P.C, P.D, inputs=["accel_lateral"], outputs=["stick_angle"])
    >>> V = control.ss(control.tf([50.0], [1, 2, 25]))
    >>> V = control.ss(V.A, V.B, V.C, V.D, inputs=["stick_angle"], outputs=["specific_force_lateral"])
    >>> loop_transfer(P, V).nstates
    4
    """
    used = [o for o in vehicle.output_labels if o in CHANNELS]
    if not used:
        raise ValueError(f"vehicle outputs {vehicle.output_labels} include none of {list(CHANNELS)}")
    vo = [list(vehicle.output_labels).index(o) for o in used]
    missing = [CHANNELS[o] for o in used if CHANNELS[o] not in pilot.input_labels]
    if missing or "stick_angle" not in pilot.output_labels:
        raise ValueError(f"pilot model lacks inputs {missing} or the output 'stick_angle'")
    pi = [list(pilot.input_labels).index(CHANNELS[o]) for o in used]
    po = [list(pilot.output_labels).index("stick_angle")]
    V = control.ss(vehicle.A, vehicle.B, np.asarray(vehicle.C)[vo], np.asarray(vehicle.D)[vo])
    P = control.ss(pilot.A, np.asarray(pilot.B)[:, pi], np.asarray(pilot.C)[po],
                   np.asarray(pilot.D)[np.ix_(po, pi)])
    L = -control.series(V, P)
    return control.ss(L.A, L.B, L.C, L.D, inputs=["stick_angle_in"], outputs=["stick_angle"],
                      name="L")


def closed_loop_poles(L, k=1.0) -> np.ndarray:
    """Eigenvalues of the loop closed as 1 + k L = 0: A - k B (1 + k D)^-1 C."""
    A, B, C, D = (np.asarray(M, float) for M in (L.A, L.B, L.C, L.D))
    return np.linalg.eigvals(A - k * B @ np.linalg.solve(np.eye(D.shape[0]) + k * D, C))


def loop_frequency_response(L, f_hz) -> np.ndarray:
    """L(j 2 pi f) (SISO), complex array."""
    return freqresp(L, f_hz)[0, 0]


def _stable(L, k, tol=1e-9):
    return bool(np.max(closed_loop_poles(L, k).real) < tol)


def _grid_hz(L, n=6000):
    lam = np.abs(np.linalg.eigvals(np.asarray(L.A, float)))
    lam = lam[lam > 0]
    lo = max(1e-5, 0.01 * lam.min() / (2 * np.pi)) if lam.size else 1e-3
    hi = 100 * lam.max() / (2 * np.pi) if lam.size else 1e3
    return np.geomspace(lo, hi, n)


def _roots(fun, f):
    """Refined roots of a real function of frequency, from sign changes on grid f."""
    v = np.array([fun(x) for x in f])
    out = []
    for i in np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]:
        out.append(brentq(fun, f[i], f[i + 1], xtol=1e-14, rtol=1e-13))
    return out


def _in_band_rhp(L, k, band):
    lam = closed_loop_poles(L, k)
    f = np.abs(lam.imag) / (2 * np.pi)
    return int(np.sum((lam.real > 0) & (f >= band[0]) & (f <= band[1])))


def _band_margin(L, bounds, band, eps=1e-6):
    """Gearing factor at which a closed-loop mode with frequency in `band` crosses into
    the right half plane (k > 1), or, if such modes are unstable at k = 1, the factor below
    which they are all stable again; (nan, nan) if neither happens."""
    inside = [b for b in bounds if band[0] <= b[1] <= band[1]]
    if _in_band_rhp(L, 1.0, band) == 0:
        for k, f in inside:
            if k > 1 and _in_band_rhp(L, k * (1 + eps), band) > _in_band_rhp(L, k * (1 - eps), band):
                return k, f
        return np.inf, np.nan
    for k, f in reversed(inside):
        if k < 1 and _in_band_rhp(L, k * (1 - eps), band) == 0:
            return k, f
    return 0.0, np.nan


def margins(L, f_hz=None, band_hz=(0.5, 30.0)) -> Margins:
    """Gain, phase and delay margins, critical frequency and closed-loop poles of
    1 + k L = 0.

    Parameters
    ----------
    L : control.StateSpace
        SISO loop transfer (`loop_transfer`).
    f_hz : array_like, optional
        Frequency grid for the crossing search (default: spanning L's eigenvalues).
    band_hz : tuple
        The PAO band (Hz): the band_* margins count only modes and crossovers in it,
        leaving out e.g. a vehicle's slow hover oscillation.

    Returns
    -------
    Margins
        All margins and the closed-loop poles.

    Examples
    --------
    >>> import control
    >>> L = control.ss(control.tf([200.0], [1, 3, 3, 1]))   # 200 / (s + 1)^3
    >>> round(margins(L).gain_margin, 6)                    # Routh: 8 / 200
    0.04
    """
    f = _grid_hz(L) if f_hz is None else np.asarray(f_hz, float)
    Lf = lambda x: loop_frequency_response(L, [x])[0]
    ol = np.linalg.eigvals(np.asarray(L.A, float))
    bounds = [(-1.0 / Lf(x).real, x) for x in _roots(lambda x: Lf(x).imag, f) if Lf(x).real < 0]
    if np.linalg.cond(np.asarray(L.A, float)) < 1e14:   # a real pole crossing s = 0
        L0 = Lf(0.0).real
        if L0 < 0:
            bounds.append((-1.0 / L0, 0.0))
    bounds.sort()
    stable = _stable(L, 1.0)
    eps = 1e-6
    up = [b for b in bounds if b[0] > 1 and stable and not _stable(L, b[0] * (1 + eps))]
    down = [b for b in bounds if b[0] < 1 and not stable and _stable(L, b[0] * (1 - eps))]
    low = [b for b in bounds if b[0] < 1 and stable and not _stable(L, b[0] * (1 - eps))]
    if stable:
        gm, fc = (up[0] if up else (np.inf, np.nan))
    else:
        gm, fc = (down[-1] if down else (0.0, np.nan))
    crossings = [(x, (180.0 + np.degrees(np.angle(Lf(x))) + 180.0) % 360.0 - 180.0)
                 for x in _roots(lambda x: abs(Lf(x)) - 1.0, f)]
    pm, fx = _smallest_phase_margin(crossings)
    in_band = [c for c in crossings if band_hz[0] <= c[0] <= band_hz[1]]
    bpm, bfx = _smallest_phase_margin(in_band)
    cl = closed_loop_poles(L, 1.0)
    bgm, bfc = _band_margin(L, bounds, band_hz)
    return Margins(stable, float(gm), pm, float(fc), fx, float(low[-1][0]) if low else 0.0,
                   complex(cl[np.argmax(cl.real)]), int(np.sum(ol.real > 0)),
                   [(float(k), float(x)) for k, x in bounds], tuple(band_hz), float(bgm), float(bfc),
                   _delay_margin(crossings, stable), bpm, bfx, _delay_margin(in_band, stable))


def _smallest_phase_margin(crossings) -> tuple:
    """(phase margin deg, crossover Hz) of the crossover with the smallest |margin|."""
    pm, fx = np.inf, np.nan
    for x, m in crossings:
        if abs(m) < abs(pm):
            pm, fx = float(m), float(x)
    return pm, fx


def _delay_margin(crossings, stable) -> float:
    """Smallest delay (s) that rotates a crossover (Hz, phase margin deg) onto -1."""
    if not stable:
        return float("nan")
    taus = [np.radians(m % 360.0) / (2 * np.pi * x) for x, m in crossings if x > 0]
    return float(min(taus)) if taus else float("inf")


def encirclements(L, k=1.0, n=20000) -> int:
    """Clockwise encirclements of -1/k by the Nyquist curve L(j w), w from -inf to inf
    (counted as the winding of 1 + k L around 0). With P open-loop poles in the right half
    plane, the closed loop has N + P right-half-plane poles. Needs no imaginary-axis poles."""
    f = _grid_hz(L, n)
    H = 1.0 + k * loop_frequency_response(L, f)
    H0 = 1.0 + k * loop_frequency_response(L, [0.0])[0]
    Hinf = 1.0 + k * float(np.asarray(L.D, float)[0, 0])
    path = np.concatenate([[Hinf], np.conj(H[::-1]), [H0], H, [Hinf]])
    turns = np.sum(np.diff(np.unwrap(np.angle(path)))) / (2 * np.pi)
    return int(round(-turns))
