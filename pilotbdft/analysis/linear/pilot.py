"""The linear pilot: one linearisation, decided by rule, for every linear tool.

Every linear answer (the state-space export, the `--linear` preview, the PAO margins, the
sensitivities, the linear forward model of identification and the claims' linear numbers)
takes the pilot's Jacobians from `linear_pilot`:

* **Operating point.** The static equilibrium solved by Newton on the static equations
  (`operating.operating_point`), not the end of a free response, so the point does not
  depend on how long a simulation ran.
* **Muscles on the kink.** The reflex law a = clip(a0 + kp x + kv v, 0, 1) (eq. 57) has a
  kink at each clip bound. A muscle whose argument lies within `KINK_TOL` of a bound at the
  operating point is *on the kink*; its clip slope is decided by the nonlinear pilot's limit
  of vanishing amplitude, never by the side that round-off falls on: the dual-input
  describing function of the one-sided clips, solved with the mean posture shift that their
  half-wave means cause (`kink.describing_slopes`, lateral cockpit acceleration at
  `kink.DESCRIBING_HZ`). Without a mean shift that slope is 1/2, the fundamental of
  max(0, s sin wt) at any amplitude s. A muscle inside (0, 1) has slope 1; one clipped beyond
  the tolerance has slope 0. The Jacobian is affine in each muscle's clip slope, so the
  rule's Jacobian is a weighted sum of Jacobians at parameter vectors that put each kinked
  argument `KINK_STEP` on either side of its bound.
* **Stability.** An equilibrium with an eigenvalue in the right half plane is refused
  (`UnstableEquilibrium`) after one retry from the end of a free response, which finds the
  stable equilibrium the sweeps run about when the Newton start fell on another one.

Where the rule is exact and where it is not: at a0 = 0 every term of the small-amplitude
problem (the clips' means, their fundamentals and the arm's linear response) scales with
the amplitude, so the slopes are amplitude-independent; what the rule leaves out is the
clips' higher harmonics fed back through the arm, and the slopes' weak dependence on the
frequency and on the excitation axis. For 0 < a0 close to the clip (beyond KINK_TOL) the
fundamental depends on a0 / (kp X) and so on the amplitude: the linear model is the limit
of vanishing amplitude, which a finite amplitude may not reach. `linear_check` measures the
difference against harmonic balance at a small amplitude for every linear answer.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pilotbdft.physiology.hill import VMAX
from pilotbdft.analysis.linear.kink import (DESCRIBING_HZ, couplings, describing_slopes,
                                            kinked_muscles)
from pilotbdft.analysis.operating import OperatingPoint, operating_point

__all__ = ["KINK_TOL", "RULE", "UnstableEquilibrium", "LinearPilot", "linear_pilot",
           "reflex_arguments", "clip_slopes", "rule_points", "CHECK_FREQS_HZ", "CHECK_AMPLITUDE",
           "CHECK_GAIN_TOL", "linear_check", "check_message"]

# activation units. Optimised activations at a bound are exactly 0 (bounded optimiser); a
# muscle within 1e-6 of a bound has a reflex swing kp x hundreds of times larger at the
# smallest amplitude the tools sweep (0.1 m/s^2), so it behaves as on the kink there.
KINK_TOL = 1e-6
# names the rule in cache keys: results cached under another rule are not reused
RULE = (f"static equilibrium by Newton; clips within {KINK_TOL:g} of a bound at the "
        f"small-amplitude describing-function slope (lateral, {DESCRIBING_HZ:g} Hz)")


class UnstableEquilibrium(ValueError):
    """The static equilibrium has an eigenvalue in the right half plane.

    Parameters
    ----------
    eigenvalue : complex
        The eigenvalue with the largest real part (1/s).
    stick_angle : float
        The stick angle at that equilibrium (rad).

    Examples
    --------
    >>> err = UnstableEquilibrium(3.6 + 0j, 0.12)
    >>> err.eigenvalue.real > 0
    True
    """

    def __init__(self, eigenvalue: complex, stick_angle: float):
        self.eigenvalue, self.stick_angle = complex(eigenvalue), float(stick_angle)
        super().__init__(f"unstable equilibrium (stick at {stick_angle:+.3g} rad): eigenvalue "
                         f"{self.eigenvalue.real:+.4g}{self.eigenvalue.imag:+.4g}j 1/s; no "
                         "linear answer is given about it")


def reflex_arguments(pm, x, p) -> np.ndarray:
    """The argument a0 + kp x + kv v of every muscle's clip (eq. 57) at state x (with a
    reflex delay in Pade form, the delayed argument the clip reads).

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x, p : ndarray
        State and parameter vectors.

    Returns
    -------
    ndarray
        One argument per muscle (activation units); empty for a model without muscles.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> eq = pm.equations()
    >>> p = eq.param_vector({"a0": [0.05] * 16})
    >>> x = eq.state_vector(pm.initial_state(0.0))
    >>> reflex_arguments(pm, x, p).shape
    (16,)
    """
    if not pm.muscles:
        return np.zeros(0)
    from pilotbdft.analysis.operating import _rates
    eq = pm.equations()
    x, p = np.asarray(x, float), np.asarray(p, float)
    rates = np.array(_rates(eq)(x, p)).ravel()
    a0, l_op = p[eq.param_slices["a0"]], p[eq.param_slices["l_op"]]
    kp, kv = float(p[eq.param_slices["kp"]][0]), float(p[eq.param_slices["kv"]][0])
    out = np.empty(len(pm.muscles))
    for i, mu in enumerate(pm.muscles):
        sl = eq.state_slices[mu["PE"].name]
        q, qdot = x[sl], rates[sl]
        length = np.linalg.norm(q)
        out[i] = a0[i] + kp * (length - l_op[i]) / mu["l_norm"] + kv * (q @ qdot / length) / VMAX
    return pm.pade_arguments(x, a0, out) if hasattr(pm, "pade_arguments") else out


def clip_slopes(arguments, tol=KINK_TOL) -> np.ndarray:
    """The clip slope the rule gives each muscle: 1 inside (0, 1), 1/2 within `tol` of a
    bound (on the kink), 0 clipped beyond it.

    Parameters
    ----------
    arguments : array_like
        Clip arguments (`reflex_arguments`).
    tol : float
        Half-width of the kink band (activation units).

    Returns
    -------
    ndarray
        Slopes, one per muscle.

    Examples
    --------
    >>> clip_slopes([0.0, 1e-12, -1e-12, 0.3, -0.2, 1.0])
    array([0.5, 0.5, 0.5, 1. , 0. , 0.5])
    """
    s = np.asarray(arguments, float)
    on_kink = (np.abs(s) <= tol) | (np.abs(s - 1.0) <= tol)
    return np.where(on_kink, 0.5, np.where((s > 0) & (s < 1), 1.0, 0.0))


@dataclass
class LinearPilot:
    """The pilot at its operating point with the kink rule applied (built by `linear_pilot`).

    Parameters
    ----------
    pm : PilotModel
        The model.
    op : OperatingPoint
        The static equilibrium and its parameter vector.
    points : tuple of ndarray
        Parameter vectors whose Jacobians, weighted by `weights`, sum to the rule's (one
        when no muscle is on the kink).
    weights : ndarray
        The weight of each point (they sum to 1).
    slopes : ndarray
        Each muscle's clip slope (0, 1, or the describing slope of a muscle on the kink).
    growth_rate : float
        Largest real part of the non-neutral eigenvalues (1/s; negative: stable).
    on_kink : list of str
        Labels of the muscles on the kink.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model(with_pilot=False)
    >>> lp = linear_pilot(pm, pm.equations().param_vector())
    >>> gain, phase = lp.bdft([2.0])
    >>> bool(gain[0] > 0)
    True
    """
    pm: object
    op: OperatingPoint
    points: tuple
    weights: np.ndarray
    slopes: np.ndarray
    growth_rate: float
    on_kink: list = field(default_factory=list)

    @property
    def x(self) -> np.ndarray:
        """The operating point's state vector."""
        return self.op.x

    @property
    def p(self) -> np.ndarray:
        """The parameter vector (l_op filled in), the point the nonlinear pilot runs at."""
        return self.op.p

    def mean(self, fn, *args) -> tuple:
        """The rule's value of a function affine in the clip slopes: the sum over `points`
        of weight_i fn(x, p_i, *args), each output as an ndarray (a tuple when fn has several)."""
        outs = [fn(self.x, p, *args) for p in self.points]
        outs = [o if isinstance(o, (tuple, list)) else (o,) for o in outs]
        avg = tuple(np.tensordot(self.weights, [np.array(o[k]) for o in outs], axes=1)
                    for k in range(len(outs[0])))
        return avg if len(avg) > 1 else avg[0]

    def jacobians(self, u=None) -> tuple:
        """(A, B) = (df/dx, df/du) at the operating point under the kink rule."""
        from pilotbdft.analysis.linear.modal import jacobian_function
        eq = self.pm.equations()
        u = np.zeros(eq.u.numel()) if u is None else np.asarray(u, float)
        return self.mean(lambda x, p: jacobian_function(eq)(0.0, x, u, p))

    def bdft(self, freqs, axis="lateral") -> tuple:
        """Linear BDFT (gain rad/(m/s^2), phase deg) of the stick angle at `freqs` (Hz),
        with the phase convention of the sweeps (`linear.linear_bdft`)."""
        from pilotbdft.analysis.linear.modal import linear_bdft
        return linear_bdft(self.pm.equations(), self.x, self.p, freqs, axis,
                           jacobians=self.jacobians())

    def dominant_mode(self, band=(0.3, 30.0), axis="lateral") -> tuple:
        """(natural frequency Hz, damping ratio) of the oscillatory mode in `band` with the
        highest resonance in the stick response (largest |residue| / |Re lambda|); (nan,
        nan) if there is none."""
        from pilotbdft.analysis.linear.modal import linear_model
        split, b, c = linear_model(self.pm.equations(), self.x, self.p, axis,
                                   jacobians=self.jacobians())
        lam = split.eigvals
        res = (c @ split.right) * (split.left.conj().T @ b)
        wn = np.abs(lam)
        keep = (lam.imag > 0) & (wn / (2 * np.pi) >= band[0]) & (wn / (2 * np.pi) <= band[1])
        if not keep.any():
            return float("nan"), float("nan")
        k = np.argmax(np.abs(res[keep]) / np.maximum(np.abs(lam[keep].real), 1e-300))
        lk = lam[keep][k]
        return float(np.abs(lk) / (2 * np.pi)), float(-lk.real / np.abs(lk))

    def summary(self) -> dict:
        """Plain-JSON description: operating point, rule and stability."""
        eq = self.pm.equations()
        return {"operating_point": "static equilibrium by Newton on the static equations",
                "stick_angle_rad": float(self.x[eq.state_slices[self.pm.stick_state].start]),
                "largest_state_rate": float(self.op.rate),
                "kink_rule": RULE,
                "muscles_on_kink": list(self.on_kink),
                "kink_slopes": {mu["label"]: float(s) for mu, s in zip(self.pm.muscles, self.slopes)
                                if mu["label"] in self.on_kink},
                "growth_rate_per_s": float(self.growth_rate)}


def _argument_gradients(pm, x, p, index, idx) -> np.ndarray:
    """d(clip argument)/dx of the muscles `index` along the feedback states `idx`, by
    central differences (the argument is smooth: a length and a lengthening speed)."""
    C = np.zeros((index.size, x.size))
    for k in idx:
        h = 1e-7 * max(1.0, abs(x[k]))
        e = np.zeros(x.size)
        e[k] = h
        C[:, k] = (reflex_arguments(pm, x + e, p)[index] - reflex_arguments(pm, x - e, p)[index]) / (2 * h)
    return C


def _describing_weights(pm, x, km, freq_hz) -> np.ndarray:
    """Each kinked clip's describing slope (the weight of its Jacobian change)."""
    from pilotbdft.analysis.linear.modal import (_feedback_states, input_direction,
                                                 jacobian_function, modal_split)
    eq = pm.equations()
    u0 = np.zeros(eq.u.numel())
    jac = lambda q: [np.array(M) for M in jacobian_function(eq)(0.0, x, u0, q)]
    (A_below, B_below), A_each = jac(km.below), [jac(q)[0] for q in km.each]
    idx = _feedback_states(eq)
    C = _argument_gradients(pm, x, km.below, km.index, idx)
    G = couplings(A_below, A_each, C)
    split = modal_split(A_below[np.ix_(idx, idx)])
    weights, _ = describing_slopes(split, B_below[idx] @ input_direction(eq), G[idx],
                                   C[:, idx], freq_hz)
    return weights


def _growth_rate(pm, x, points, weights) -> tuple:
    """Largest real part among the non-neutral eigenvalues of the rule's Jacobian, and
    that eigenvalue (the neutral cluster of redundant coordinates is left out)."""
    from pilotbdft.analysis.linear.modal import _feedback_states, jacobian_function
    eq = pm.equations()
    u = np.zeros(eq.u.numel())
    A = np.tensordot(weights, [np.array(jacobian_function(eq)(0.0, x, u, p)[0]) for p in points], axes=1)
    idx = _feedback_states(eq)
    A = A[np.ix_(idx, idx)]
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-9 * max(np.linalg.norm(A, 2), 1e-300)]
    if not lam.size:
        return -np.inf, complex("nan")
    k = int(np.argmax(lam.real))
    return float(lam[k].real), complex(lam[k])


def rule_points(pm, x, p, tol=KINK_TOL) -> tuple:
    """The kink rule at (x, p): the parameter vectors whose Jacobians, weighted, give the
    rule's, their weights, each muscle's clip slope, and the labels of the muscles on the kink.

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    x, p : ndarray
        An equilibrium state and its parameter vector.
    tol : float
        Half-width of the kink band (activation units).

    Returns
    -------
    tuple
        (points, weights, slopes, labels on the kink).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model(with_pilot=False)
    >>> eq = pm.equations()
    >>> points, weights, slopes, kinked = rule_points(pm, eq.state_vector(pm.initial_state(0.0)), eq.param_vector())
    >>> len(points), weights.tolist(), kinked
    (1, [1.0], [])
    """
    p = np.asarray(p, float)
    if not pm.muscles:
        return (p,), np.ones(1), np.ones(0), []
    eq = pm.equations()
    gains = [float(p[eq.param_slices[k]][0]) for k in ("kp", "kv")]
    if not any(gains) or pm.options.smooth_clip is not None:
        tol = -1.0   # no reflex (its clip slope multiplies nothing) or no kink: none on the kink
    arguments = reflex_arguments(pm, x, p)
    slopes = clip_slopes(arguments, tol)
    on_kink = slopes == 0.5
    if not on_kink.any():
        return (p,), np.ones(1), slopes, []
    km = kinked_muscles(eq, p, arguments, on_kink)
    w = _describing_weights(pm, np.asarray(x, float), km, DESCRIBING_HZ)
    slopes[km.index] = np.where(km.upper, 1.0 - w, w)
    labels = [pm.muscles[i]["label"] for i in km.index]
    return (km.below,) + km.each, np.concatenate([[1.0 - w.sum()], w]), slopes, labels


def _at(pm, op, tol):
    points, weights, slopes, labels = rule_points(pm, op.x, op.p, tol)
    growth, lam = _growth_rate(pm, op.x, points, weights)
    return LinearPilot(pm, op, points, weights, slopes, growth, labels), lam


def linear_pilot(pm, p, x_start=None, *, kink_tol=KINK_TOL, require_stable=True) -> LinearPilot:
    """The pilot linearised by rule at its static equilibrium (see the module docstring).

    Parameters
    ----------
    pm : PilotModel
        The pilot (or bare-stick) model.
    p : ndarray
        Parameter vector (alpha, kp, kv, a0, ...); l_op is filled in as the model's reflex
        reading requires.
    x_start : ndarray, optional
        Start of the equilibrium search (sets the conserved quantities); default the
        reference posture.
    kink_tol : float
        Half-width of the kink band around each clip bound (activation units).
    require_stable : bool
        Raise `UnstableEquilibrium` when no stable equilibrium is found.

    Returns
    -------
    LinearPilot
        The operating point, the rule's evaluation points, slopes and growth rate.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> p = pm.equations().param_vector({"kp": 0.5, "alpha": 1.0, "a0": [0.05] * 16})
    >>> lp = linear_pilot(pm, p)
    >>> A, B = lp.jacobians()
    >>> lp.growth_rate < 0
    True
    """
    lp, lam = _at(pm, operating_point(pm, p, x_start), kink_tol)
    if lp.growth_rate > 0 and pm.muscles:   # another equilibrium: the one a free response reaches
        from pilotbdft.analysis.equilibrium import settle
        eq = pm.equations()
        x0 = eq.state_vector(pm.initial_state(0.0)) if x_start is None else x_start
        settled = settle(eq, lp.p, x0)[0]
        retry, lam2 = _at(pm, operating_point(pm, p, settled), kink_tol)
        if retry.growth_rate < lp.growth_rate:
            lp, lam = retry, lam2
    if require_stable and lp.growth_rate > 0:
        eq = pm.equations()
        raise UnstableEquilibrium(lam, lp.x[eq.state_slices[pm.stick_state].start])
    return lp


# The check every linear answer carries: the linear BDFT against harmonic balance at a small
# amplitude. The frequencies span the band below, at and above the pilot's resonance; the
# amplitude is a tenth of the main job's, where the response is within the clip rule's reach.
CHECK_FREQS_HZ = (0.8, 2.0, 4.0)
CHECK_AMPLITUDE = 0.1      # m/s^2
CHECK_GAIN_TOL = 0.01      # relative; stated before any run, never tuned


def _setting_of(lp):
    from pilotbdft.analysis.steady.sweep import Setting
    eq, pm = lp.pm.equations(), lp.pm
    value = lambda name: float(lp.p[eq.param_slices[name]][0]) if name in eq.param_slices else 0.0
    a0 = lp.p[eq.param_slices["a0"]] if pm.muscles else None
    return Setting(value("kp"), value("kv"), value("alpha") if "alpha" in eq.param_slices else 1.0,
                   CHECK_AMPLITUDE, pm.with_pilot), a0


def linear_check(lp, freqs=CHECK_FREQS_HZ, amplitude=CHECK_AMPLITUDE, tol=CHECK_GAIN_TOL) -> dict:
    """The linear pilot's BDFT against the nonlinear pilot's, solved by harmonic balance at
    a small amplitude.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot to check.
    freqs : sequence of float
        Frequencies (Hz).
    amplitude : float
        Acceleration amplitude of the nonlinear sweep (m/s^2).
    tol : float
        Largest relative gain difference for the verdict "agrees".

    Returns
    -------
    dict
        Plain-JSON record: the rule, frequencies, both gains and phases, the differences
        and the verdict ("agrees", "differs", or "not evaluated" with the reason).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model(with_pilot=False)
    >>> check = linear_check(linear_pilot(pm, pm.equations().param_vector()), freqs=[2.0])
    >>> check["verdict"]
    'agrees'
    """
    import dataclasses
    from pilotbdft.analysis.steady.sweep import SweepRunner
    freqs = [float(f) for f in freqs]
    record = {"rule": f"linear gain within {100 * tol:g} % of harmonic balance at "
                      f"{amplitude:g} m/s^2", "amplitude_mps2": float(amplitude),
              "frequencies_hz": freqs, "units": {"gain": "rad/(m/s^2)", "phase": "deg"}}
    if lp.pm.symbolic_paths:
        return {**record, "verdict": "not evaluated: a model with symbolic data-file quantities"}
    setting, a0 = _setting_of(lp)
    ds = SweepRunner(lp.pm).run(dataclasses.replace(setting, amplitude=float(amplitude)), freqs, a0)
    g_lin, ph_lin = lp.bdft(freqs)
    g_nl, ph_nl, ok = ds["gain"].values, ds["phase"].values, ds["converged"].values
    rel = g_lin / g_nl - 1.0
    dph = (ph_lin - ph_nl + 180.0) % 360.0 - 180.0
    worst = float(np.max(np.abs(rel)))
    verdict = ("not evaluated: the nonlinear sweep did not converge" if not np.all(ok)
               else "agrees" if worst <= tol else "differs")
    return {**record, "gain_linear": g_lin.tolist(), "gain_nonlinear": g_nl.tolist(),
            "phase_linear": ph_lin.tolist(), "phase_nonlinear": ph_nl.tolist(),
            "gain_relative_difference": rel.tolist(), "phase_difference_deg": dph.tolist(),
            "max_gain_relative_difference": worst, "verdict": verdict}


def check_message(check: dict) -> str | None:
    """One line for the user when a check did not agree (None when it did).

    Parameters
    ----------
    check : dict
        A `linear_check` record.

    Returns
    -------
    str or None
        The warning text.

    Examples
    --------
    >>> check_message({"verdict": "agrees"}) is None
    True
    """
    if check.get("verdict") == "agrees":
        return None
    if check.get("verdict") != "differs":
        return f"linear pilot not checked: {check.get('verdict')}"
    rel = np.abs(check["gain_relative_difference"])
    k = int(np.argmax(rel))
    return (f"the linear pilot's gain differs from harmonic balance at "
            f"{check['amplitude_mps2']:g} m/s^2 by {100 * rel[k]:.2g} % at "
            f"{check['frequencies_hz'][k]:g} Hz (rule: {check['rule']})")
