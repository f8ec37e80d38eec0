"""The weighted least-squares problem of an identification: unknowns, their ranges, and
the residuals against the stated noise.

Unknowns z: kp, ln alpha, and the optional nuisance parameters a measurement has
(`NUISANCE`): a gain scale c (sensor calibration; fitted as ln c), a constant phase
offset phi0 (deg), or a pure delay tau (ms). The fitted response is

    G_fit(f) = c * G_model(f; kp, alpha) * exp(j (phi0 - 2 pi f tau))

and the residuals (`Problem.residuals`) are

    r_gain  = (ln|G_fit| - ln G_meas) / gain_sigma
    r_phase = wrap(arg G_fit - phase_meas) / phase_sigma_deg,

so that sum(r^2) is -2 ln L (up to a constant) under independent Gaussian noise of the
stated standard deviations. The nuisance parameters enter linearly in ln G, so their
Jacobian columns are exact constants.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NUISANCE", "Unknowns", "Problem", "wrap_deg"]

# name -> (fitted coordinate, search range in that coordinate, physical range or None).
# assumption: the search ranges are wide for a calibrated rig (a factor 2 in gain, 30 deg,
# 50 ms) and can be changed by the caller's bounds; a delay is >= 0 (a lag, physically).
NUISANCE = {
    "gain_scale": ("ln_gain_scale", (np.log(0.5), np.log(2.0)), None),
    "phase_offset": ("phase_offset_deg", (-30.0, 30.0), None),
    "delay": ("delay_ms", (0.0, 50.0), (0.0, np.inf)),
}


def wrap_deg(deg):
    """Angles wrapped to [-180, 180) deg.

    Parameters
    ----------
    deg : array_like
        Angles in degrees.

    Returns
    -------
    numpy.ndarray
        The same angles, wrapped.

    Examples
    --------
    >>> wrap_deg([190.0, -181.0]).tolist()
    [-170.0, 179.0]
    """
    return (np.asarray(deg, float) + 180.0) % 360.0 - 180.0


@dataclass
class Unknowns:
    """Names, search ranges and physical ranges of the fitted coordinates.

    Parameters
    ----------
    names : list of str
        Coordinate names ("kp", "ln_alpha", then nuisance coordinates).
    lo, hi : numpy.ndarray
        Search range of each coordinate.
    physical_lo, physical_hi : numpy.ndarray
        Physical range of each coordinate (-inf / inf where there is none): an interval
        clipped at a search bound that is also a physical bound is an answer, not a
        warning.

    Examples
    --------
    >>> u = Unknowns.of((0.0, 2.0), (0.5, 8.0), ("gain_scale",))
    >>> u.names, bool(u.physical_lo[0] == 0.0)
    (['kp', 'ln_alpha', 'ln_gain_scale'], True)
    """
    names: list
    lo: np.ndarray
    hi: np.ndarray
    physical_lo: np.ndarray
    physical_hi: np.ndarray

    @classmethod
    def of(cls, kp_bounds, alpha_bounds, nuisance=()):
        """The unknowns of a fit: kp >= 0 and alpha > 0 physically, plus `nuisance`."""
        unknown = [k for k in nuisance if k not in NUISANCE]
        if unknown or ("phase_offset" in nuisance and "delay" in nuisance):
            raise ValueError(f"nuisance parameters are {', '.join(NUISANCE)} (phase_offset or "
                             f"delay, not both), got {', '.join(nuisance)}")
        names, lo, hi = ["kp", "ln_alpha"], [kp_bounds[0], np.log(alpha_bounds[0])], \
            [kp_bounds[1], np.log(alpha_bounds[1])]
        plo, phi = [0.0, -np.inf], [np.inf, np.inf]
        for k in nuisance:
            name, (a, b), phys = NUISANCE[k]
            names.append(name), lo.append(a), hi.append(b)
            plo.append(phys[0] if phys else -np.inf), phi.append(phys[1] if phys else np.inf)
        return cls(names, np.array(lo, float), np.array(hi, float), np.array(plo), np.array(phi))

    def value(self, i, zi):
        """The reported value of coordinate i (alpha and the gain scale un-logged)."""
        return float(np.exp(zi)) if self.names[i].startswith("ln_") else float(zi)

    def label(self, i):
        """The reported name of coordinate i ("alpha" for ln_alpha)."""
        return self.names[i][3:] if self.names[i].startswith("ln_") else self.names[i]


class Problem:
    """Weighted residuals in z for one forward model and one measured BDFT.

    Parameters
    ----------
    model : callable
        (kp, alpha, freqs) -> (complex G, complex d ln G / d(kp, ln alpha) or None).
    meas : Measured
        The data.
    noise : NoiseModel
        The stated noise (weights).
    unknowns : Unknowns
        The coordinates (kp, ln alpha and the nuisance ones).
    jac_model : callable, optional
        A model whose Jacobian stands in when `model` has none (the linearised one for
        the nonlinear sweep).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> f = np.array([1.0, 2.0])
    >>> model = lambda kp, alpha, f: (np.exp(kp + 1j * alpha * f), None)
    >>> meas = NS(frequency_hz=f, gain=np.exp([0.5, 0.5]), phase_deg=np.zeros(2))
    >>> p = Problem(model, meas, NS(gain_sigma=0.1, phase_sigma_deg=1.0, use_phase=False),
    ...             Unknowns.of((0, 1), (0.5, 2)))
    >>> p.residuals(np.array([0.6, 0.0])).round(6).tolist()
    [1.0, 1.0]
    """

    def __init__(self, model, meas, noise, unknowns, jac_model=None):
        self.model, self.jac_model, self.unknowns = model, jac_model, unknowns
        self.f = np.asarray(meas.frequency_hz, float)
        self.lng = np.log(np.maximum(np.asarray(meas.gain, float), 1e-300))
        self.ph = np.asarray(meas.phase_deg, float)
        self.sg, self.sp, self.use_phase = noise.gain_sigma, noise.phase_sigma_deg, noise.use_phase
        self.names = unknowns.names
        self._cache = {}

    @property
    def n_residuals(self):
        return self.f.size * (2 if self.use_phase else 1)

    def _eval(self, z):
        key = tuple(np.round(np.asarray(z[:2], float), 12))
        if key not in self._cache:
            G, jac = self.model(float(z[0]), float(np.exp(z[1])), self.f)
            if jac is None and self.jac_model is not None:
                jac = self.jac_model(float(z[0]), float(np.exp(z[1])), self.f)[1]
            self._cache[key] = (G, jac)
        return self._cache[key]

    def log_response(self, z):
        """ln G_fit at z (complex: ln gain + j phase in rad), nuisance included."""
        G = self._eval(z)[0]
        out = np.log(np.maximum(np.abs(G), 1e-300)) + 1j * np.angle(G)
        for name, v in zip(self.names[2:], z[2:]):
            out = out + {"ln_gain_scale": v, "phase_offset_deg": 1j * np.radians(v),
                         "delay_ms": -1j * 2 * np.pi * self.f * v * 1e-3}[name]
        return out

    def residuals(self, z):
        """Weighted residuals (gain block, then phase block)."""
        lg = self.log_response(z)
        r = [(lg.real - self.lng) / self.sg]
        if self.use_phase:
            r.append(wrap_deg(np.degrees(lg.imag) - self.ph) / self.sp)
        return np.concatenate(r)

    def jacobian(self, z):
        """d residuals / dz (exact for the nuisance; the model's for kp, ln alpha)."""
        jac = self._eval(z)[1]
        cols = [jac[:, 0], jac[:, 1]]
        for name in self.names[2:]:
            cols.append({"ln_gain_scale": np.ones(self.f.size) + 0j,
                         "phase_offset_deg": np.full(self.f.size, 1j * np.pi / 180),
                         "delay_ms": -1j * 2 * np.pi * self.f * 1e-3}[name])
        J = np.column_stack(cols)
        rows = [np.real(J) / self.sg]
        if self.use_phase:
            rows.append(np.degrees(np.imag(J)) / self.sp)
        return np.vstack(rows)

    def cost(self, z):
        """sum(r^2) = chi^2 at z."""
        r = self.residuals(z)
        return float(r @ r)
