"""Identification of the neuromuscular setting (kp, alpha) from a measured BDFT, with
confidence intervals on the stated noise, model adequacy, and warnings.

Residuals and unknowns: `problem` (kp, ln alpha and optional nuisance parameters: a gain
scale, a constant phase offset or a pure delay, each with its own interval). The noise
(`NoiseModel`: gain_sigma of ln gain, default 0.05; phase_sigma_deg, default 5 deg) is
taken as stated: chi^2 = sum r^2 is -2 ln L. A coarse grid over (kp, ln alpha) picks the
start (the nuisance parameters solved linearly at each grid point), then bounded least
squares (trust-region reflective) refines it.

Intervals (`intervals`): 95 % profile-likelihood intervals (default; `interval="wald"`
for the quadratic ones), clipped to the search range with a note when the clipped end is
a physical limit (kp = 0) and a warning when it is not. When the chi-square test of the
residuals rejects the stated noise (p < 0.05) the intervals are widened by the Birge
ratio chi^2 / dof, and the fit says so.

Model adequacy before parameters (`adequacy`, rules stated before any fit): reduced chi^2
above its 99.9 % quantile, or reduced chi^2 > 1 with residual signs along frequency that
change too rarely (runs test) or keep one sign (sign test), p < `ADEQUACY_P`, in the gain
or the phase series: every parameter is then "not identifiable: the model does not
explain these data" and the intervals are declared unreliable. Other warnings: an
estimate at a search bound that is not a physical limit, a search stopped at its cap.
Identifiability of each parameter: the 95 % half-width relative to its search range
("well determined" < 10 %, "weakly determined" < 50 %, else "not identifiable from these
frequencies"), the correlation of kp and ln alpha and the singular values of the
weighted Jacobian (the Fisher information's roots).

Forward models: `LinearBDFT` (the linearised response at the static equilibrium: exact
derivatives, fast) or `SweepBDFT` (the nonlinear sweep at the measurement amplitude).
`identify` fits with the linear one and checks it against the nonlinear sweep at the
estimate; where they differ by more than `model_tolerance` noise standard deviations it
refits with the nonlinear sweep (the linear model's Jacobian) and says so; the profile
is then computed on the linear model times the (fixed) nonlinear/linear ratio at the
estimate, which equals the sweep there.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from pilotbdft.analysis.identification.adequacy import (ADEQUACY_P, NOT_IDENTIFIABLE, chi2_test,
                                                        runs_test, sign_test, structure_p)
from pilotbdft.analysis.identification.null import (NO_PILOT, StickAlone, compare_with_stick,
                                                    stick_chi2)
from pilotbdft.analysis.identification.intervals import (Q95, WIDEN_P, Interval, profile_interval,
                                                         wald_halfwidths)
from pilotbdft.analysis.identification.problem import Problem, Unknowns, wrap_deg
from pilotbdft.analysis.operating import reflex_params
from pilotbdft.analysis.sensitivity import ResponseForms, response_sensitivity
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner

__all__ = ["LinearBDFT", "SweepBDFT", "Identification", "FitOptions", "NoiseModel", "identify",
           "WELL", "WEAK", "ADEQUACY_P", "NOT_IDENTIFIABLE", "NO_PILOT", "runs_test", "sign_test"]

WELL, WEAK = 0.10, 0.50   # 95 % half-width / search range: identifiability classes


class LinearBDFT:
    """Linearised BDFT at (kp, alpha) with fixed activations a0: returns the complex
    response and d ln G / d(kp, ln alpha) (exact). Results are remembered (the last
    `MEMO` settings): the start grid's points recur across tasks and fits."""
    MEMO = 512

    def __init__(self, pm, a0, kv=0.0, axis="lateral"):
        self.pm, self.eq, self.kv = pm, pm.equations(), kv
        self.a0 = np.asarray(a0, float)
        self.forms = ResponseForms(pm, axis)
        self._done = []   # ((kp, ln alpha), equilibrium configuration): warm starts
        self._memo = {}
        self.evaluations = 0

    def __call__(self, kp, alpha, freqs):
        key = (float(kp), float(alpha), np.asarray(freqs, float).tobytes())
        if key not in self._memo:
            if len(self._memo) >= self.MEMO:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = self._evaluate(kp, alpha, freqs)
        G, jac = self._memo[key]
        return G.copy(), jac.copy()

    def _evaluate(self, kp, alpha, freqs):
        # l_op at this setting's operating point (held fixed in the Jacobian)
        pv = reflex_params(self.pm, self.eq.param_vector({"kp": kp, "kv": self.kv,
                                                          "alpha": alpha, "a0": self.a0}))
        here = np.array([kp, np.log(alpha)])
        z0 = min(self._done, key=lambda d: np.sum((d[0] - here) ** 2))[1] if self._done else None
        r = response_sensitivity(self.pm, pv, freqs, forms=self.forms, z0=z0, resonance=False)
        if r.equilibrium_residual > 1e-6:   # a far jump: restart from the free response
            r = response_sensitivity(self.pm, pv, freqs, forms=self.forms, resonance=False)
        self._done.append((here, r.z_eq))
        self.evaluations += 1
        dlnG = r.d_log_gain + 1j * np.radians(r.d_phase_deg)
        jac = np.column_stack([dlnG[:, self.eq.param_slices["kp"]].ravel(),
                               alpha * dlnG[:, self.eq.param_slices["alpha"]].ravel()])
        return r.gain * np.exp(1j * np.radians(r.phase_deg)), jac


class SweepBDFT:
    """Nonlinear sweep (periodic steady state) at the measurement amplitude; no Jacobian."""

    def __init__(self, runner: SweepRunner, a0, kv=0.0, amplitude=1.0):
        self.runner, self.a0, self.kv, self.amplitude = runner, np.asarray(a0, float), kv, amplitude
        self.evaluations = 0

    def __call__(self, kp, alpha, freqs):
        ds = self.runner.run(Setting(kp, self.kv, alpha, self.amplitude, True), freqs, self.a0)
        self.evaluations += 1
        order = np.argsort(np.argsort(freqs))   # the dataset is sorted by frequency
        g, ph = ds["gain"].values[order], ds["phase"].values[order]
        return g * np.exp(1j * np.radians(ph)), None


@dataclass
class Identification:
    """Estimate, 95 % intervals, fit statistics, identifiability, warnings and notes.

    `intervals` holds every fitted coordinate (kp, alpha and the nuisance parameters, in
    reported units): estimate, low, high, the Wald interval and which ends were clipped.
    `warnings` make the command exit 1; `notes` (an interval at a physical limit, widened
    intervals) do not."""
    kp: float
    alpha: float
    kp_interval: tuple
    alpha_interval: tuple
    standard_errors: dict
    correlation: float
    singular_values: list
    identifiability: dict
    reduced_chi2: float
    rms_gain_error: float
    rms_phase_error_deg: float
    evaluations: int
    forward_model: str
    model_check: dict
    warnings: list = field(default_factory=list)
    weights: dict = field(default_factory=dict)
    runs_test_p: float = 1.0   # model adequacy (`runs_test`), the smaller of gain and phase
    chi2: float = float("nan")
    dof: int = 0
    chi2_p: float = float("nan")
    interval_method: str = "profile"
    interval_scale: float = 1.0
    intervals: dict = field(default_factory=dict)
    nuisance: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    stick_alone: dict = None   # the null model's comparison (`null.compare_with_stick`)

    def summary(self) -> str:
        """One paragraph for reports."""
        lines = [f"kp = {self.kp:.4g} (95 % {self.kp_interval[0]:.4g} .. {self.kp_interval[1]:.4g}, "
                 f"{self.identifiability['kp']}), alpha = {self.alpha:.4g} (95 % "
                 f"{self.alpha_interval[0]:.4g} .. {self.alpha_interval[1]:.4g}, "
                 f"{self.identifiability['alpha']}); correlation {self.correlation:+.2f}; "
                 f"chi^2 {self.chi2:.3g} on {self.dof} dof (p = {self.chi2_p:.2g}); "
                 f"{self.evaluations} evaluations ({self.forward_model}, {self.interval_method} intervals)"]
        lines += [f"{k} = {v['estimate']:.4g} (95 % {v['low']:.4g} .. {v['high']:.4g})"
                  for k, v in self.intervals.items() if k in self.nuisance]
        lines += [f"note: {w}" for w in self.notes]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _grid_start(problem, lo, hi, grid):
    """The best grid point over (kp, ln alpha); nuisance coordinates solved linearly."""
    best = (np.inf, None)
    for kp in np.linspace(lo[0], hi[0], grid[0]):
        for la in np.linspace(lo[1], hi[1], grid[1]):
            z = np.concatenate([[kp, la], np.clip(np.zeros(lo.size - 2), lo[2:], hi[2:])])
            if lo.size > 2:
                J = problem.jacobian(z)[:, 2:]
                z[2:] = np.clip(z[2:] - np.linalg.lstsq(J, problem.residuals(z), rcond=None)[0],
                                lo[2:], hi[2:])
            best = min(best, (problem.cost(z), tuple(z)), key=lambda b: b[0])
    return np.array(best[1])


def _solve(problem, z0, lo, hi, max_evaluations):
    jac = problem.jacobian if (problem._eval(z0)[1] is not None) else "2-point"
    return least_squares(problem.residuals, z0, jac=jac, bounds=(lo, hi), method="trf",
                         x_scale=0.05 * (hi - lo), max_nfev=max_evaluations,
                         xtol=1e-8, ftol=1e-10, gtol=1e-10)


@dataclass(frozen=True)
class NoiseModel:
    """The assumed measurement noise, which weights the residuals.

    Parameters
    ----------
    gain_sigma : float
        Standard deviation of ln gain (0.05: 5 %).
    phase_sigma_deg : float
        Standard deviation of the phase (deg).
    use_phase : bool
        Whether the phase is fitted (False: the gain only).

    Examples
    --------
    >>> NoiseModel(phase_sigma_deg=3.0).gain_sigma
    0.05
    """
    gain_sigma: float = 0.05
    phase_sigma_deg: float = 5.0
    use_phase: bool = True


@dataclass(frozen=True)
class FitOptions:
    """How `identify` searches (kp, alpha), and the conditions it holds fixed.

    Parameters
    ----------
    kp_bounds, alpha_bounds : tuple of float
        Search ranges (alpha > 0; searched in ln alpha).
    kv : float
        The lengthening-speed reflex gain, held fixed.
    amplitude : float
        The measurement's excitation amplitude (m/s^2): the nonlinear sweep's.
    grid : tuple of int
        Points per parameter of the start grid.
    max_evaluations : int
        Cap of the least-squares refinement.
    forward : {"auto", "linear", "nonlinear"}
        The forward model: linearised, nonlinear sweep, or "auto" (linear, checked
        against the sweep at the estimate and refitted with it if they differ by more
        than `model_tolerance` noise standard deviations).
    model_tolerance : float
        See `forward`.
    interval : {"profile", "wald"}
        Profile-likelihood or quadratic (Wald) intervals (`intervals`).
    nuisance : tuple of str
        Nuisance parameters fitted too: "gain_scale", and "phase_offset" or "delay"
        (`problem.NUISANCE`).
    null_model : bool
        Compare with the stick alone, no pilot (`null`; needs a pilot model): when it
        explains the data as well, kp and alpha are "not identifiable from these data".

    Examples
    --------
    >>> FitOptions(forward="linear").grid
    (4, 4)
    """
    kp_bounds: tuple = (0.0, 2.0)
    alpha_bounds: tuple = (0.5, 8.0)
    kv: float = 0.0
    amplitude: float = 1.0
    grid: tuple = (4, 4)
    max_evaluations: int = 60
    forward: str = "auto"
    model_tolerance: float = 0.25
    interval: str = "profile"
    nuisance: tuple = ()
    null_model: bool = True


def _fit_options(options, noise, changes):
    """(FitOptions, NoiseModel) with the field keywords `changes` on top of each."""
    fit = FitOptions() if options is None else options
    noise = NoiseModel() if noise is None else noise
    unknown = set(changes) - set(FitOptions.__dataclass_fields__) - set(NoiseModel.__dataclass_fields__)
    if unknown:
        raise TypeError(f"identify(): unexpected keyword(s) {', '.join(sorted(unknown))}")
    pick = lambda cls: {k: v for k, v in changes.items() if k in cls.__dataclass_fields__}
    return dataclasses.replace(fit, **pick(FitOptions)), dataclasses.replace(noise, **pick(NoiseModel))


class _Corrected:
    """The linear model times a fixed complex ratio (nonlinear / linear at the estimate)."""

    def __init__(self, lin, ratio):
        self.lin, self.ratio = lin, ratio

    def __call__(self, kp, alpha, f):
        G, jac = self.lin(kp, alpha, f)
        return G * self.ratio, jac


def identify(pm, meas, a0, options: FitOptions | None = None,
             noise: NoiseModel | None = None, *, runner=None, linear=None,
             **changes) -> Identification:
    """Best (kp, alpha) for a measured BDFT with fixed activations.

    See the module doc for the residuals, intervals and warnings.

    Parameters
    ----------
    pm : PilotModel
        The model.
    meas : analysis.identification.measured.Measured
        The measured BDFT (one task).
    a0 : array_like
        Activations, held fixed.
    options : FitOptions, optional
        Bounds, kv, amplitude, start grid, cap, forward model, intervals, nuisance
        parameters (default `FitOptions()`).
    noise : NoiseModel, optional
        The assumed noise (default `NoiseModel()`).
    runner : SweepRunner, optional
        The nonlinear sweep's runner to reuse (default a new one of `pm`).
    linear : LinearBDFT, optional
        A LinearBDFT of `pm` and `a0` to reuse (its compiled functions and equilibria)
        across calls.
    **changes
        Fields of `options` or `noise` to replace, e.g. ``forward="linear"``.

    Returns
    -------
    Identification

    Examples
    --------
    >>> from pilotbdft.analysis.identification.measured import Measured
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm, a0, f = build_pilot_model(), np.full(16, 0.05), np.array([1.0, 2.0, 4.0])
    >>> lin = LinearBDFT(pm, a0)
    >>> G, _ = lin(0.8, 2.0, f)
    >>> meas = Measured(f, np.abs(G), np.degrees(np.angle(G)), np.array(["x"] * 3))
    >>> est = identify(pm, meas, a0, forward="linear", grid=(2, 2), linear=lin)
    >>> round(est.kp, 3), round(est.alpha, 3)
    (0.8, 2.0)
    >>> est.kp_interval[0] < 0.8 < est.kp_interval[1]    # the width of the stated noise
    True
    """
    o, n = _fit_options(options, noise, changes)
    if o.forward not in ("auto", "linear", "nonlinear"):
        raise ValueError(f"forward must be auto, linear or nonlinear, got {o.forward!r}")
    if o.interval not in ("profile", "wald"):
        raise ValueError(f"interval must be profile or wald, got {o.interval!r}")
    unknowns = Unknowns.of(o.kp_bounds, o.alpha_bounds, tuple(o.nuisance))
    lo, hi = unknowns.lo, unknowns.hi
    if not (o.kp_bounds[0] < o.kp_bounds[1] and 0 < o.alpha_bounds[0] < o.alpha_bounds[1]):
        raise ValueError("empty search range: need kp_min < kp_max and 0 < alpha_min < alpha_max")
    lin = linear if linear is not None else LinearBDFT(pm, a0, o.kv)
    n0 = lin.evaluations
    prob = Problem(lin, meas, n, unknowns)
    sol = _solve(prob, _grid_start(prob, lo, hi, o.grid), lo, hi, o.max_evaluations)
    name, check, nl, profile_prob = "linearised", {}, None, prob
    if o.forward != "linear":
        nl = SweepBDFT(runner or SweepRunner(pm), a0, o.kv, o.amplitude)
        check = _model_check(lin, nl, sol.x, prob.f, o.amplitude)
        if (o.forward == "nonlinear" or check["max_gain_diff"] > o.model_tolerance * n.gain_sigma
                or check["max_phase_diff_deg"] > o.model_tolerance * n.phase_sigma_deg):
            prob = Problem(nl, meas, n, unknowns, jac_model=lin)
            sol = _solve(prob, sol.x, lo, hi, o.max_evaluations)
            name = "nonlinear sweep (Jacobian of the linearised model)"
            kp, alpha = float(sol.x[0]), float(np.exp(sol.x[1]))
            profile_prob = Problem(_Corrected(lin, nl(kp, alpha, prob.f)[0] / lin(kp, alpha, prob.f)[0]),
                                   meas, n, unknowns)
    out = _statistics(prob, profile_prob, sol.x, unknowns, o.interval)
    out.update(evaluations=lin.evaluations - n0 + (nl.evaluations if nl else 0), forward_model=name,
               model_check=check, interval_method=o.interval,
               weights={"gain_sigma": n.gain_sigma, "phase_sigma_deg": n.phase_sigma_deg if n.use_phase else None})
    if o.null_model and getattr(pm, "with_pilot", False):
        _against_the_stick(out, pm, meas, n, unknowns, o)
    if sol.status == 0:
        out["warnings"].append(f"the search stopped at its cap of {o.max_evaluations} evaluations "
                               "before converging: the estimate may not be the best fit")
    return Identification(**out)


def _against_the_stick(out, pm, meas, noise, unknowns, o):
    """The null model (`null`): the stick alone; flags kp and alpha when it explains the data."""
    stick = StickAlone(pm.params, "linear" if o.forward == "linear" else "nonlinear", o.amplitude)
    chi2, nuis, k0 = stick_chi2(stick(np.asarray(meas.frequency_hz, float)), meas, noise, unknowns)
    rec, warning = compare_with_stick(out["chi2"], unknowns.lo.size, chi2, k0)
    out["stick_alone"] = {**rec, "nuisance": nuis, "forward": stick.forward}
    if warning:
        out["warnings"].insert(0, warning)
        out["identifiability"].update(kp=NO_PILOT, alpha=NO_PILOT)
    out["evaluations"] += stick.evaluations


def _model_check(lin, nl, z, f, amplitude):
    """Largest differences between the linearised and nonlinear responses at z."""
    Gl, _ = lin(float(z[0]), float(np.exp(z[1])), f)
    Gn, _ = nl(float(z[0]), float(np.exp(z[1])), f)
    return {"amplitude_mps2": amplitude, "kp": float(z[0]), "alpha": float(np.exp(z[1])),
            "max_gain_diff": float(np.max(np.abs(np.log(np.abs(Gn) / np.abs(Gl))))),
            "max_phase_diff_deg": float(np.max(np.abs(wrap_deg(np.degrees(np.angle(Gn / Gl))))))}


def _intervals(prob, z, u, method, wald, threshold):
    """{coordinate index: Interval} by the profile likelihood or the Wald rule."""
    out = {}
    for i in range(z.size):
        if method == "profile" and np.isfinite(threshold):
            out[i] = profile_interval(prob, z, i, (u.lo, u.hi), threshold, wald[i])
        else:
            low, high = z[i] - wald[i], z[i] + wald[i]
            out[i] = Interval(max(low, u.lo[i]), min(high, u.hi[i]),
                              tuple(k for k, c in (("lower", low < u.lo[i]), ("upper", high > u.hi[i])) if c))
    return out


def _clip_messages(u, i, iv, warnings, notes):
    for end in iv.clipped:
        bound = u.lo[i] if end == "lower" else u.hi[i]
        physical = bound <= u.physical_lo[i] if end == "lower" else bound >= u.physical_hi[i]
        side = "below" if end == "lower" else "above"
        if physical:
            notes.append(f"the 95 % interval of {u.label(i)} reaches its physical limit "
                         f"{u.value(i, bound):.4g}: clipped there")
        else:
            warnings.append(f"the 95 % interval of {u.label(i)} reaches {side} "
                            f"{u.value(i, bound):.4g}, outside its search range: clipped there; "
                            "the data may call for a value outside it")


def _statistics(prob, profile_prob, z, u, method) -> dict:
    r, J = prob.residuals(z), prob.jacobian(z)
    n, k, warnings, notes = r.size, z.size, [], []
    dof = n - k
    chi2 = float(r @ r)
    s2 = chi2 / max(dof, 1)
    p_chi2 = chi2_test(chi2, dof) if dof > 0 else float("nan")
    scale = s2 if (dof > 0 and p_chi2 < WIDEN_P and s2 > 1.0) else 1.0
    if scale > 1.0:
        notes.append(f"the residuals exceed the stated noise (chi-square test p = {p_chi2:.2g} "
                     f"< {WIDEN_P:g}): intervals widened by sqrt(chi^2/dof) = {np.sqrt(scale):.3g}")
    if dof <= 0:
        warnings.append(f"{n} residuals for {k} unknowns: no test of the model against the noise")
    wald = wald_halfwidths(J, scale)
    ivs = _intervals(profile_prob, z, u, method, wald, Q95 * scale)
    ident, table = {}, {}
    for i in range(k):
        iv, key = ivs[i], u.label(i)
        rel = (iv.high - iv.low) / 2 / (u.hi[i] - u.lo[i])
        ident[key] = ("well determined" if rel < WELL else "weakly determined" if rel < WEAK
                      else "not identifiable from these frequencies")
        ident[f"{key}_halfwidth_per_range"] = float(rel)
        span = 1e-3 * (u.hi[i] - u.lo[i])
        for edge, at in (("lower", z[i] - u.lo[i] < span), ("upper", u.hi[i] - z[i] < span)):
            phys = u.lo[i] <= u.physical_lo[i] if edge == "lower" else u.hi[i] >= u.physical_hi[i]
            if at:
                (notes if phys else warnings).append(
                    f"{key} = {u.value(i, z[i]):.4g} is at its {edge} bound" +
                    (" (a physical limit)" if phys else ": the data may call for a value outside "
                     "the search range; its interval is not reliable"))
        _clip_messages(u, i, iv, warnings, notes)
        table[key] = {"estimate": u.value(i, z[i]), "low": u.value(i, iv.low), "high": u.value(i, iv.high),
                      "clipped": list(iv.clipped), "wald_low": u.value(i, max(z[i] - wald[i], u.lo[i])),
                      "wald_high": u.value(i, min(z[i] + wald[i], u.hi[i])), "profile_evaluations": iv.evaluations}
    ng = prob.f.size
    p_runs = min(structure_p(r[:ng]), structure_p(r[ng:]) if prob.use_phase else 1.0)
    reasons = []
    if dof > 0 and s2 > 1.0 and p_runs < ADEQUACY_P:
        reasons.append(f"residuals {np.sqrt(s2):.2g} x the stated noise, and their signs along "
                       f"frequency too rarely change or too often agree: runs or sign test p = "
                       f"{p_runs:.2g} < {ADEQUACY_P:g}")
    limit = float(stats.chi2.ppf(0.999, max(dof, 1)) / max(dof, 1))
    if dof > 0 and s2 > limit:
        reasons.append(f"misfit far above the stated noise: reduced chi^2 {s2:.3g} > {limit:.3g}, "
                       f"residuals {np.sqrt(s2):.2g} x the noise level")
    for why in reasons:
        warnings.append(f"{NOT_IDENTIFIABLE} ({why}); the intervals are not reliable")
    if reasons:
        ident.update({u.label(i): NOT_IDENTIFIABLE for i in range(k)})
    cov = scale * np.linalg.pinv(J.T @ J)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = float(cov[0, 1] / (se[0] * se[1])) if np.all(se[:2] > 0) else float("nan")
    return dict(kp=float(z[0]), alpha=float(np.exp(z[1])),
                kp_interval=(table["kp"]["low"], table["kp"]["high"]),
                alpha_interval=(table["alpha"]["low"], table["alpha"]["high"]),
                standard_errors={u.names[i]: float(se[i]) for i in range(k)}, correlation=corr,
                singular_values=np.linalg.svd(J, compute_uv=False).tolist(), identifiability=ident,
                reduced_chi2=s2, rms_gain_error=float(np.sqrt(np.mean((r[:ng] * prob.sg) ** 2))),
                rms_phase_error_deg=float(np.sqrt(np.mean((r[ng:] * prob.sp) ** 2))) if prob.use_phase else float("nan"),
                runs_test_p=p_runs, warnings=warnings, chi2=chi2, dof=int(dof), chi2_p=p_chi2,
                interval_scale=float(scale), intervals=table, notes=notes,
                nuisance={u.label(i): table[u.label(i)]["estimate"] for i in range(2, k)})
