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

from pilotbdft.analysis.linear.check import (CHECK_AMPLITUDE, CHECK_FREQS_HZ, CHECK_GAIN_TOL,
                                             check_message, linear_check)
from pilotbdft.analysis.linear.clips import KINK_TOL, ClipLinearisation
from pilotbdft.analysis.linear.kink import (DESCRIBING_HZ, ClipLoop, describing_slopes,
                                            kinked_muscles)
from pilotbdft.analysis.operating import OperatingPoint, operating_point

__all__ = ["KINK_TOL", "RULE", "UnstableEquilibrium", "LinearPilot", "linear_pilot",
           "rule_points", "CHECK_FREQS_HZ", "CHECK_AMPLITUDE",
           "CHECK_GAIN_TOL", "linear_check", "check_message"]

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
                "clip_slopes": {mu["label"]: float(s) for mu, s in zip(self.pm.muscles, self.slopes)},
                "muscles_on_kink": list(self.on_kink),
                "kink_slopes": {mu["label"]: float(s) for mu, s in zip(self.pm.muscles, self.slopes)
                                if mu["label"] in self.on_kink},
                "growth_rate_per_s": float(self.growth_rate)}


def _describing_weights(pm, x, km, freq_hz) -> np.ndarray:
    """Each kinked clip's describing slope in the limit of vanishing amplitude."""
    from pilotbdft.analysis.linear.modal import (_feedback_states, input_direction,
                                                 jacobian_function, modal_split)
    eq = pm.equations()
    idx = _feedback_states(eq)
    A, B = (np.array(M) for M in jacobian_function(eq)(0.0, x, np.zeros(eq.u.numel()), km.clipped))
    clips = ClipLinearisation(pm, x, km.clipped, idx, km.index)
    loop = ClipLoop(modal_split(A[np.ix_(idx, idx)]), B[idx] @ input_direction(eq),
                    clips.columns, clips.gradients, km.bound)
    return describing_slopes(loop, 1.0, freq_hz)[0]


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
    clips = ClipLinearisation(pm, x, p)
    slopes = clips.slopes(tol)
    on_kink = slopes == 0.5
    if not on_kink.any():
        return (p,), np.ones(1), slopes, []
    km = kinked_muscles(eq, p, clips.arguments, on_kink)
    w = _describing_weights(pm, np.asarray(x, float), km, DESCRIBING_HZ)
    slopes[km.index] = w
    labels = [pm.muscles[i]["label"] for i in km.index]
    return (km.clipped,) + km.each, np.concatenate([[1.0 - w.sum()], w]), slopes, labels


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
        reading requires. A model with a reflex delay in exact form is linearised in its
        Pade form (order ``options.reflex_delay_pade``; the returned pilot's ``pm``).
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
    o = getattr(pm, "options", None)
    if o is not None and getattr(o, "reflex_delay", 0.0) > 0 and o.reflex_delay_form == "exact":
        if x_start is not None:
            raise ValueError("x_start belongs to the model's own states; a reflex delay is "
                             "linearised in Pade form, whose states differ (give pm.pade())")
        pm = pm.pade()   # a delay has no finite state space: its Pade form of stated order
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


