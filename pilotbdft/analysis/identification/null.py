"""Is there a pilot in the data at all? The stick alone as the null model of a fit.

A curve the pilot model reproduces within the stated noise can still be one that the stick
alone, with no pilot holding it, explains as well: then the data say nothing about the
pilot, and kp and alpha are not identifiable from them, however small their intervals.
Rule, stated before any run (docs/sensitivity.md, section 3):

* The null model M0 is the stick alone: the bare stick of the `bdft` job (no arm, no
  muscles; kp and alpha do not enter), built from the same data file, with the same
  nuisance parameters as the fit (gain scale, phase offset or delay), fitted on the same
  stated noise; `StickAlone` gives its response (the linearised one on the linear path,
  else the nonlinear sweep at the measurement amplitude).
* The pilot model M1 has the two parameters kp and alpha more. On the stated noise
  chi^2 = -2 ln L + const for both, so AIC = chi^2 + 2 k. The two models are not nested
  (no (kp, alpha) removes the arm), so the likelihood ratio has no chi-square law here,
  and they are compared by AIC:

      delta AIC = AIC(stick alone) - AIC(pilot) = chi^2_stick - chi^2_pilot - 2 (k1 - k0).

* Unless delta AIC > `AIC_MARGIN` (2; Burnham and Anderson: a model within 2 of the best
  has substantial support; the same margin as the a0 policies), the pilot's parameters
  are "not identifiable from these data" (`NO_PILOT`). With k1 - k0 = 2 the pilot must
  lower chi^2 by more than 6, which is also the 95 % likelihood-ratio cut chi^2_2(0.95) =
  5.99 that two extra parameters would face were the models nested.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from pilotbdft.analysis.identification.problem import Problem

__all__ = ["AIC_MARGIN", "NO_PILOT", "StickAlone", "stick_chi2", "compare_with_stick"]

AIC_MARGIN = 2.0
NO_PILOT = ("not identifiable from these data: the stick alone (no pilot) explains them "
            "as well as the pilot model")


class StickAlone:
    """The BDFT of the stick with no pilot holding it (the `bdft` job's bare stick).

    Parameters
    ----------
    params : PilotParams
        The data file the pilot model was built from (its stick and vehicle parts).
    forward : {"linear", "nonlinear"}
        The linearised response, or the nonlinear sweep at `amplitude`.
    amplitude : float
        Acceleration amplitude of the measurement (m/s^2), for the sweep.
    axis : str
        Excitation axis of the linearised response.

    Examples
    --------
    >>> from pilotbdft.pilot.params import load_pilot
    >>> G = StickAlone(load_pilot())(np.array([1.0, 4.0]))
    >>> G.shape, bool(np.all(np.abs(G) > 0))
    ((2,), True)
    """

    def __init__(self, params, forward="linear", amplitude=1.0, axis="lateral"):
        self.params, self.forward, self.amplitude, self.axis = params, forward, amplitude, axis
        self._pm, self._memo = None, {}
        self.evaluations = 0

    def __call__(self, freqs) -> np.ndarray:
        """Complex response at `freqs` (Hz), in their order (remembered per frequency set)."""
        f = np.asarray(freqs, float)
        key = f.tobytes()
        if key not in self._memo:
            from pilotbdft.pilot.assembly import build_pilot_model
            if self._pm is None:
                self._pm = build_pilot_model(self.params, with_pilot=False)
            self._memo[key] = self._linear(f) if self.forward == "linear" else self._sweep(f)
            self.evaluations += 1
        return self._memo[key].copy()

    def _linear(self, f):
        from pilotbdft.analysis.linear.pilot import linear_pilot
        g, ph = linear_pilot(self._pm, self._pm.equations().param_vector()).bdft(f, self.axis)
        return np.asarray(g, float) * np.exp(1j * np.radians(np.asarray(ph, float)))

    def _sweep(self, f):
        from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
        ds = SweepRunner(self._pm).run(Setting(0.0, 0.0, 1.0, self.amplitude, False), f, None)
        order = np.argsort(np.argsort(f))   # the dataset is sorted by frequency
        return ds["gain"].values[order] * np.exp(1j * np.radians(ds["phase"].values[order]))


def stick_chi2(G, meas, noise, unknowns) -> tuple:
    """chi^2 of the stick alone against the data, its nuisance parameters fitted.

    Parameters
    ----------
    G : numpy.ndarray
        The stick alone's complex response at the measured frequencies.
    meas : Measured
        The data.
    noise : NoiseModel
        The stated noise.
    unknowns : Unknowns
        The pilot fit's coordinates: kp and ln alpha are ignored, the nuisance ones fitted
        within their search ranges.

    Returns
    -------
    tuple
        (chi^2, {nuisance name: estimate in reported units}, number of fitted parameters).

    Examples
    --------
    Data = the stick times a gain of 1.1: chi^2 is 0 with the gain scale fitted
    >>> from types import SimpleNamespace as NS
    >>> from pilotbdft.analysis.identification.problem import Unknowns
    >>> G = np.array([1.0 + 1j, 2.0, 0.5j])
    >>> meas = NS(frequency_hz=np.array([1.0, 2.0, 3.0]), gain=1.1 * np.abs(G),
    ...           phase_deg=np.degrees(np.angle(G)))
    >>> noise = NS(gain_sigma=0.05, phase_sigma_deg=5.0, use_phase=True)
    >>> c, nuis, k = stick_chi2(G, meas, noise, Unknowns.of((0, 2), (0.5, 8), ("gain_scale",)))
    >>> round(c, 9), round(nuis["gain_scale"], 6), k
    (0.0, 1.1, 1)
    """
    model = lambda kp, alpha, f: (G, np.zeros((G.size, 2), complex))
    prob = Problem(model, meas, noise, unknowns)
    z = np.concatenate([[unknowns.lo[0], unknowns.lo[1]], np.clip(np.zeros(unknowns.lo.size - 2),
                                                                    unknowns.lo[2:], unknowns.hi[2:])])
    k = z.size - 2
    if k:
        lo, hi = unknowns.lo[2:], unknowns.hi[2:]
        full = lambda zn: np.concatenate([z[:2], zn])
        sol = least_squares(lambda zn: prob.residuals(full(zn)), z[2:],
                            jac=lambda zn: prob.jacobian(full(zn))[:, 2:], bounds=(lo, hi),
                            method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        z = full(sol.x)
    nuis = {unknowns.label(i): unknowns.value(i, z[i]) for i in range(2, z.size)}
    return prob.cost(z), nuis, k


def compare_with_stick(chi2_pilot, k_pilot, chi2_stick, k_stick) -> tuple:
    """The rule of the module doc: is a pilot in the data?

    Parameters
    ----------
    chi2_pilot, chi2_stick : float
        chi^2 of the pilot fit and of the stick alone, on the same stated noise.
    k_pilot, k_stick : int
        Their numbers of fitted parameters.

    Returns
    -------
    tuple
        (record, warning): the record has both chi^2 and AIC, delta_aic (stick minus
        pilot) and pilot_detected; warning is None, or the line starting with `NO_PILOT`.

    Examples
    --------
    >>> rec, w = compare_with_stick(20.0, 2, 25.0, 0)    # 5 lower: not more than 2 + 4
    >>> rec["delta_aic"], rec["pilot_detected"], w.startswith(NO_PILOT)
    (1.0, False, True)
    >>> compare_with_stick(20.0, 2, 120.0, 0)[1] is None
    True
    """
    aic_p, aic_s = float(chi2_pilot + 2 * k_pilot), float(chi2_stick + 2 * k_stick)
    delta = aic_s - aic_p
    rec = {"chi2_pilot": float(chi2_pilot), "k_pilot": int(k_pilot), "chi2_stick": float(chi2_stick),
           "k_stick": int(k_stick), "aic_pilot": aic_p, "aic_stick": aic_s, "delta_aic": delta,
           "margin": AIC_MARGIN, "pilot_detected": bool(delta > AIC_MARGIN)}
    if rec["pilot_detected"]:
        return rec, None
    return rec, (f"{NO_PILOT} (AIC of the stick alone minus the pilot's = {delta:.3g}, not above "
                 f"{AIC_MARGIN:g}; chi^2 {chi2_stick:.3g} with {k_stick} against {chi2_pilot:.3g} "
                 f"with {k_pilot} fitted parameters); the fitted kp and alpha are not estimates of a pilot")
