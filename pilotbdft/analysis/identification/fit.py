"""Identification of the neuromuscular setting (kp, alpha) from a measured BDFT, with
confidence intervals, warnings, and how well the given frequencies pin each one down.

Residuals (stated weights; `gain_sigma`, `phase_sigma_deg` are the assumed measurement
noise, standard deviations):

    r_gain  = (ln G_model(f) - ln G_meas(f)) / gain_sigma          (default 0.05: 5 %)
    r_phase = wrap(phase_model - phase_meas) / phase_sigma_deg      (default 5 deg)

Phase is used by default (`use_phase=False` drops it). The unknowns are (kp, ln alpha),
bounded; a coarse grid picks the start, then bounded least squares (trust-region
reflective) refines it. Intervals are Jacobian-based: cov = s^2 (J^T J)^-1 with the
residual variance s^2 = SSR / (n - 2) and Student-t quantiles (alpha's interval is the
exponential of ln alpha's). Warnings: an estimate at a bound, a search that stopped at
its evaluation cap, and a misfit far above the stated noise (reduced chi^2 above its
99.9 % quantile: the model cannot explain the data), and residuals at least the size of
the stated noise that change sign along frequency too rarely or keep one sign
(`runs_test`, `sign_test`, p below `ADEQUACY_P`): the curve is one the pilot model cannot make (a bare stick, a flat curve),
and both parameters are then "not identifiable". Identifiability of each parameter:
the 95 % half-width relative to its search range ("well determined" < 10 %, "weakly
determined" < 50 %, else "not identifiable from these frequencies"), the correlation of
the two and the singular values of the weighted Jacobian (the Fisher information's roots).

Forward models: `LinearBDFT` (the linearised response at the static equilibrium: exact
derivatives, fast) or `SweepBDFT` (the nonlinear sweep at the measurement amplitude).
`identify` fits with the linear one and checks it against the nonlinear sweep at the
estimate; where they differ by more than `model_tolerance` of the noise it refits with
the nonlinear sweep (using the linear Jacobian) and says so.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from pilotbdft.analysis.operating import reflex_params
from pilotbdft.analysis.sensitivity import ResponseForms, response_sensitivity
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner

__all__ = ["LinearBDFT", "SweepBDFT", "Identification", "FitOptions", "NoiseModel", "identify",
           "WELL", "WEAK", "ADEQUACY_P", "NOT_IDENTIFIABLE", "runs_test", "sign_test"]

WELL, WEAK = 0.10, 0.50   # 95 % half-width / search range: identifiability classes
# Model adequacy, stated before any fit: residuals at least the stated noise (reduced
# chi^2 > 1) whose signs along frequency change too rarely (exact runs test) or agree too
# often (sign test), in the gain or the phase series, p below 0.005.
ADEQUACY_P = 0.005
NOT_IDENTIFIABLE = "not identifiable: the model does not explain these data"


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


def _structure_p(r) -> float:
    """The smaller of the runs and sign tests' p-values of one residual series."""
    return min(runs_test(r), sign_test(r)) if np.size(r) else 1.0


class LinearBDFT:
    """Linearised BDFT at (kp, alpha) with fixed activations a0: returns the complex
    response and d ln G / d(kp, ln alpha) (exact)."""

    def __init__(self, pm, a0, kv=0.0, axis="lateral"):
        self.pm, self.eq, self.kv = pm, pm.equations(), kv
        self.a0 = np.asarray(a0, float)
        self.forms = ResponseForms(pm, axis)
        self._done = []   # ((kp, ln alpha), equilibrium configuration): warm starts
        self.evaluations = 0

    def __call__(self, kp, alpha, freqs):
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
    """Estimate, 95 % intervals, fit statistics, identifiability and warnings."""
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

    def summary(self) -> str:
        """One paragraph for reports."""
        lines = [f"kp = {self.kp:.4g} (95 % {self.kp_interval[0]:.4g} .. {self.kp_interval[1]:.4g}, "
                 f"{self.identifiability['kp']}), alpha = {self.alpha:.4g} (95 % "
                 f"{self.alpha_interval[0]:.4g} .. {self.alpha_interval[1]:.4g}, "
                 f"{self.identifiability['alpha']}); correlation {self.correlation:+.2f}; "
                 f"reduced chi^2 {self.reduced_chi2:.3g}; {self.evaluations} evaluations "
                 f"({self.forward_model})"]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _wrap(deg):
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


class _Problem:
    """Weighted residuals in z = (kp, ln alpha) for one forward model."""

    def __init__(self, model, meas, gain_sigma, phase_sigma_deg, use_phase, jac_model=None):
        self.model, self.jac_model = model, jac_model
        self.f = np.asarray(meas.frequency_hz, float)
        self.lng, self.ph = np.log(np.maximum(meas.gain, 1e-300)), np.asarray(meas.phase_deg, float)
        self.sg, self.sp, self.use_phase = gain_sigma, phase_sigma_deg, use_phase
        self._cache = {}

    def _eval(self, z):
        key = tuple(np.round(z, 12))
        if key not in self._cache:
            G, jac = self.model(float(z[0]), float(np.exp(z[1])), self.f)
            if jac is None and self.jac_model is not None:
                jac = self.jac_model(float(z[0]), float(np.exp(z[1])), self.f)[1]
            self._cache[key] = (G, jac)
        return self._cache[key]

    def residuals(self, z):
        G = self._eval(z)[0]
        r = [(np.log(np.maximum(np.abs(G), 1e-300)) - self.lng) / self.sg]
        if self.use_phase:
            r.append(_wrap(np.degrees(np.angle(G)) - self.ph) / self.sp)
        return np.concatenate(r)

    def jacobian(self, z):
        jac = self._eval(z)[1]
        rows = [np.real(jac) / self.sg]
        if self.use_phase:
            rows.append(np.degrees(np.imag(jac)) / self.sp)
        return np.vstack(rows)


def _grid_start(problem, bounds, grid):
    kps = np.linspace(bounds[0][0], bounds[1][0], grid[0])
    las = np.linspace(bounds[0][1], bounds[1][1], grid[1])
    cost = lambda z: float(np.sum(problem.residuals(z) ** 2))
    return min((np.array([k, a]) for k in kps for a in las), key=cost)


def _solve(problem, z0, bounds, max_evaluations):
    jac = problem.jacobian if (problem._eval(z0)[1] is not None) else "2-point"
    return least_squares(problem.residuals, z0, jac=jac, bounds=bounds, method="trf",
                         x_scale=np.array([0.1, 0.1]), max_nfev=max_evaluations,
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


def _fit_options(options, noise, changes):
    """(FitOptions, NoiseModel) with the field keywords `changes` on top of each."""
    fit = FitOptions() if options is None else options
    noise = NoiseModel() if noise is None else noise
    unknown = set(changes) - set(FitOptions.__dataclass_fields__) - set(NoiseModel.__dataclass_fields__)
    if unknown:
        raise TypeError(f"identify(): unexpected keyword(s) {', '.join(sorted(unknown))}")
    pick = lambda cls: {k: v for k, v in changes.items() if k in cls.__dataclass_fields__}
    return dataclasses.replace(fit, **pick(FitOptions)), dataclasses.replace(noise, **pick(NoiseModel))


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
        Bounds, kv, amplitude, start grid, cap, forward model (default `FitOptions()`).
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
    """
    o, n = _fit_options(options, noise, changes)
    kp_bounds, alpha_bounds, kv, amplitude, grid = (o.kp_bounds, o.alpha_bounds, o.kv,
                                                    o.amplitude, o.grid)
    max_evaluations, forward, model_tolerance = o.max_evaluations, o.forward, o.model_tolerance
    gain_sigma, phase_sigma_deg, use_phase = n.gain_sigma, n.phase_sigma_deg, n.use_phase
    if forward not in ("auto", "linear", "nonlinear"):
        raise ValueError(f"forward must be auto, linear or nonlinear, got {forward!r}")
    lo = np.array([kp_bounds[0], np.log(alpha_bounds[0])])
    hi = np.array([kp_bounds[1], np.log(alpha_bounds[1])])
    if not np.all(hi > lo):
        raise ValueError("empty search range: need kp_min < kp_max and 0 < alpha_min < alpha_max")
    lin = linear if linear is not None else LinearBDFT(pm, a0, kv)
    n0 = lin.evaluations
    prob = _Problem(lin, meas, gain_sigma, phase_sigma_deg, use_phase)
    sol = _solve(prob, _grid_start(prob, (lo, hi), grid), (lo, hi), max_evaluations)
    name, check, evals = "linearised", {}, lin.evaluations - n0
    if forward != "linear":
        nl = SweepBDFT(runner or SweepRunner(pm), a0, kv, amplitude)
        check = _model_check(lin, nl, sol.x, prob.f, amplitude)
        if (forward == "nonlinear" or check["max_gain_diff"] > model_tolerance * gain_sigma
                or check["max_phase_diff_deg"] > model_tolerance * phase_sigma_deg):
            prob = _Problem(nl, meas, gain_sigma, phase_sigma_deg, use_phase, jac_model=lin)
            sol = _solve(prob, sol.x, (lo, hi), max_evaluations)
            name = "nonlinear sweep (Jacobian of the linearised model)"
        evals = lin.evaluations - n0 + nl.evaluations
    out = _statistics(prob, sol, lo, hi)
    out.update(evaluations=evals, forward_model=name, model_check=check,
               weights={"gain_sigma": gain_sigma, "phase_sigma_deg": phase_sigma_deg if use_phase else None})
    if sol.status == 0:
        out["warnings"].append(f"the search stopped at its cap of {max_evaluations} evaluations "
                               "before converging: the estimate may not be the best fit")
    return Identification(**out)


def _model_check(lin, nl, z, f, amplitude):
    """Largest differences between the linearised and nonlinear responses at z."""
    Gl, _ = lin(float(z[0]), float(np.exp(z[1])), f)
    Gn, _ = nl(float(z[0]), float(np.exp(z[1])), f)
    return {"amplitude_mps2": amplitude,
            "max_gain_diff": float(np.max(np.abs(np.log(np.abs(Gn) / np.abs(Gl))))),
            "max_phase_diff_deg": float(np.max(np.abs(_wrap(np.degrees(np.angle(Gn / Gl))))))}


def _outside_range(z, half, lo, hi) -> list:
    """Warnings for 95 % intervals that reach beyond the search range (z = kp, ln alpha)."""
    out = []
    for i, key in enumerate(("kp", "alpha")):
        low, high = z[i] - half[i], z[i] + half[i]
        show = (lambda v: v) if i == 0 else np.exp
        if np.isfinite(half[i]) and (low < lo[i] or high > hi[i]):
            side = f"below {show(lo[i]):.4g}" if low < lo[i] else f"above {show(hi[i]):.4g}"
            out.append(f"the 95 % interval of {key} reaches {side}, outside its search range: "
                       "the data may call for a value outside it")
    return out


def _statistics(prob, sol, lo, hi) -> dict:
    z, r, J = sol.x, prob.residuals(sol.x), prob.jacobian(sol.x)
    n, warnings = r.size, []
    dof = max(n - 2, 1)
    if n <= 2:
        warnings.append(f"{n} residuals for 2 unknowns: no residual variance, intervals not defined")
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    t = float(stats.t.ppf(0.975, dof))
    half = t * se if n > 2 else np.full(2, np.inf)
    corr = float(cov[0, 1] / (se[0] * se[1])) if np.all(se > 0) else float("nan")
    ident = {}
    for i, key in enumerate(("kp", "alpha")):
        rel = half[i] / (hi[i] - lo[i])
        ident[key] = ("well determined" if rel < WELL else "weakly determined" if rel < WEAK
                      else "not identifiable from these frequencies")
        ident[f"{key}_halfwidth_per_range"] = float(rel)
        span = 1e-3 * (hi[i] - lo[i])
        if z[i] - lo[i] < span or hi[i] - z[i] < span:
            val = z[i] if i == 0 else np.exp(z[i])
            edge = "lower" if z[i] - lo[i] < span else "upper"
            warnings.append(f"{key} = {val:.4g} is at its {edge} bound: the data may call for a "
                            "value outside the search range; its interval is not reliable")
    ng = prob.f.size
    p_runs = min(_structure_p(r[:ng]), _structure_p(r[ng:]) if prob.use_phase else 1.0)
    if n > 2 and s2 > 1.0 and p_runs < ADEQUACY_P:
        warnings.append(f"{NOT_IDENTIFIABLE} (residuals {np.sqrt(s2):.2g} x the stated noise, "
                        f"and their signs along frequency too rarely change or too often agree: "
                        f"runs or sign test p = {p_runs:.2g} < {ADEQUACY_P:g})")
        ident.update(kp=NOT_IDENTIFIABLE, alpha=NOT_IDENTIFIABLE)
    limit = float(stats.chi2.ppf(0.999, dof) / dof)
    if n > 2 and s2 > limit:
        warnings.append(f"{NOT_IDENTIFIABLE} (misfit far above the stated noise: reduced chi^2 "
                        f"{s2:.3g} > {limit:.3g}, residuals {np.sqrt(s2):.2g} x the noise level)")
        ident.update(kp=NOT_IDENTIFIABLE, alpha=NOT_IDENTIFIABLE)
    warnings += _outside_range(z, half, lo, hi)
    return dict(kp=float(z[0]), alpha=float(np.exp(z[1])),
                kp_interval=(float(z[0] - half[0]), float(z[0] + half[0])),
                alpha_interval=(float(np.exp(z[1] - half[1])), float(np.exp(z[1] + half[1]))),
                standard_errors={"kp": float(se[0]), "ln_alpha": float(se[1])}, correlation=corr,
                singular_values=np.linalg.svd(J, compute_uv=False).tolist(), identifiability=ident,
                reduced_chi2=s2, rms_gain_error=float(np.sqrt(np.mean((r[:ng] * prob.sg) ** 2))),
                rms_phase_error_deg=float(np.sqrt(np.mean((r[ng:] * prob.sp) ** 2))) if prob.use_phase else float("nan"),
                runs_test_p=p_runs, warnings=warnings)
