"""The task costs on the linear pilot: H2 norms from Lyapunov equations.

The task parameters are theta = (kp, kv, c):

* kp, kv: the reflex gains of eq. (57), global (one value for all 16 muscles);
* c: the co-contraction, a lower bound on every muscle's activation with the posture
  re-solved: a0(c) minimises the static posture error (the static part of eq. 59: the
  joint rotations and the stick angle at the operating point) by bounded least squares on
  a0 in [c, 1] (with a small preference `PREFER_LOW` for low activation: 16 activations
  for 10 posture components). The model's 16 muscles have no exact antagonist null space, so the posture
  cannot be held exactly as c grows: its error is reported (`posture_error_deg`), not
  constrained. c >= `C_MIN` (a tonic floor) keeps every clip off its kink.

At each theta the linear pilot (`linear_pilot`, `linearize_pilot`: the static equilibrium
by Newton and the kink rule) is augmented with the muscles' activation deviations as
outputs (clip slope of the rule times the Jacobian of the clip argument a0 + kp x + kv v
in the state, by central differences: `linear.clips.ClipLinearisation`), reduced to its
minimal part and put in series with the disturbance's shaping filter (`disturbance`). The
Lyapunov equation A P + P A^T + B B^T = 0 of the series system gives every output's
variance:

* ``stick_angle_variance_rad2``: E[theta_stick^2];
* ``grip_force_variance_N2``: E[F^2] of the lateral force of the forearm on hand + stick
  (output `grip_force_lateral`);
* effort E[sum_i a_i^2] = sum_i a0_i^2 (static) + sum_i Var(a_i) (dynamic), activations
  dimensionless.

With a reflex delay the linear pilot is the model's Padé form (`PilotModel.pade`), and the
activation rows read the delayed argument the clip reads (a0 + C z + D s, affine in the
gains: its state gradient is taken at three gain pairs). The Padé form is all-pass, so the
delay leaves each activation's variance what the undelayed signal's would be.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from pilotbdft.analysis.activations.graph import posture_vector
from pilotbdft.analysis.linear.clips import ClipLinearisation
from pilotbdft.analysis.linear.pilot import linear_pilot
from pilotbdft.analysis.linear.statespace import freqresp, linearize_pilot
from pilotbdft.analysis.operating import operating_point
from pilotbdft.analysis.tasks.disturbance import Disturbance, shaping_filter

__all__ = ["CostOptions", "TaskPilot", "lyapunov_variances", "minimal_part", "cost_of",
           "INPUT_NAMES", "OUTPUT_NAMES", "C_MIN", "REFERENCE", "TASK_ERROR"]

POSTURE_SCALE_DEG = 1.0     # deg: residual scale of the posture least squares
NEUTRAL_TOL = 1e-4          # 1/s: modes below this are the redundant coordinates' (as reduce)
# the co-contraction's lower end: a tonic floor of 0.5 % activation on every muscle.
# Assumption: keeps every clip off its kink (a0 = 0 would put it there), so the linear
# pilot has slope 1 on every muscle and no kink rule enters the task costs.
C_MIN = 0.005
# deg-equivalent per unit activation above c: among postures held equally well the least
# activation (the static problem has 16 activations for 10 posture components)
PREFER_LOW = 1e-2
REFERENCE = (0.0, 0.0, C_MIN)   # the reference pilot: no reflex, the floor's posture solution
INPUT_NAMES = ["accel_lateral", "grip_force_lateral"]
OUTPUT_NAMES = ["stick_angle", "grip_force_lateral"]


@dataclass(frozen=True)
class CostOptions:
    """What a task's cost is.

    Parameters
    ----------
    weight : float
        The effort weight w, one for all tasks (dimensionless: both terms are divided by
        their value at the reference pilot theta = 0). Assumption: 1, i.e. halving the
        task error is worth a 50 % rise in effort over the relaxed posture's; not tuned.
    disturbance : Disturbance
        The stated disturbance.
    alpha : float
        Factor on the passive joint stiffness and damping (not optimised).

    Examples
    --------
    >>> CostOptions().weight
    1.0
    """
    weight: float = 1.0
    disturbance: Disturbance = field(default_factory=Disturbance)
    alpha: float = 1.0


def lyapunov_variances(sys, noise: control.StateSpace) -> tuple:
    """Output covariance of `sys` driven by `noise` (white, unit intensity, into a
    strictly proper shaping filter), from one Lyapunov equation.

    Parameters
    ----------
    sys : control.StateSpace
        Stable linear system whose inputs are the filter's outputs.
    noise : control.StateSpace
        The shaping filter (strictly proper).

    Returns
    -------
    tuple
        (output covariance matrix, the series system's (A, B, C)).

    Examples
    --------
    >>> G = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> F = control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> cov, _ = lyapunov_variances(G, F)
    >>> round(float(cov[0, 0]), 6)   # int |1/((jw+1)(jw+2))|^2 dw/2pi = 1/12
    0.083333
    """
    Af, Bf, Cf = (np.asarray(M, float) for M in (noise.A, noise.B, noise.C))
    Ap, Bp, Cp, Dp = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    nf, n = Af.shape[0], Ap.shape[0]
    A = np.block([[Af, np.zeros((nf, n))], [Bp @ Cf, Ap]])
    B = np.vstack([Bf, np.zeros((n, Bf.shape[1]))])
    C = np.hstack([Dp @ Cf, Cp])
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return C @ P @ C.T, (A, B, C)


class TaskPilot:
    """The linear pilot as a function of the task parameters theta = (kp, kv, c).

    Parameters
    ----------
    pm : PilotModel
        The pilot model (with muscles); with a reflex delay, its Padé form.
    options : CostOptions, optional
        Effort weight, disturbance and alpha.
    reference : dict, optional
        The reference pilot's terms, which every cost is divided by (default: this
        pilot's at `REFERENCE`; pilots at other alpha take the default alpha's).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> tp = TaskPilot(build_pilot_model())
    >>> t = tp.terms((0.5, 0.0, C_MIN))
    >>> bool(t["stick_angle_variance_rad2"] > 0), round(tp.cost("relax", REFERENCE), 6)
    (True, 1.0)
    """

    def __init__(self, pm, options: CostOptions | None = None, reference: dict | None = None):
        self.pm, self.options = pm, CostOptions() if options is None else options
        self.eq = pm.equations()
        self.noise = shaping_filter(self.options.disturbance)
        self._nodes = {}
        self.reference = self.terms(REFERENCE) if reference is None else dict(reference)

    # --- the posture solution at each co-contraction
    def _params(self, a0, kp=0.0, kv=0.0):
        return self.eq.param_vector({"kp": kp, "kv": kv, "alpha": self.options.alpha, "a0": a0})

    def _posture(self, a0, x_start=None):
        op = operating_point(self.pm, self._params(np.clip(a0, 0.0, 1.0)), x_start)
        return posture_vector(self.pm, op.x) / np.radians(POSTURE_SCALE_DEG), op

    def _posture_jacobian(self, a0, x_start, h=1e-6):
        x = self._posture(a0, x_start)[1].x
        cols = [(self._posture(a0 + h * e, x)[0] - self._posture(a0 - h * e, x)[0])
                / (2 * h) for e in np.eye(a0.size)]
        return np.array(cols).T

    def _posture_solution(self, c, start, x_start):
        from scipy.optimize import least_squares
        warm = {"x": x_start}   # each equilibrium solve starts from the last one

        def residual(a):
            r, op = self._posture(a, warm["x"])
            warm["x"] = op.x
            return np.concatenate([r, PREFER_LOW * (a - c)])

        def jacobian(a):
            return np.vstack([self._posture_jacobian(a, warm["x"]), PREFER_LOW * np.eye(a.size)])
        sol = least_squares(residual, np.clip(start, c, 1.0), bounds=(c, 1.0), jac=jacobian,
                            method="trf", xtol=1e-8, ftol=1e-8, gtol=1e-8, max_nfev=100)
        return np.clip(sol.x, c, 1.0)

    def node(self, c) -> dict:
        """The posture solution with every activation at least c (cached per c): a0, the
        operating point, the posture error (deg) and the gradients of the clip arguments'
        stretch and lengthening-speed parts in the state."""
        key = float(c)
        if key not in self._nodes:
            if not C_MIN <= key <= 1.0:
                raise ValueError(f"co-contraction c must lie in [{C_MIN:g}, 1], got {key:g}")
            near = min(self._nodes, key=lambda k: abs(k - key), default=None)
            n = len(self.pm.muscles)
            start = np.full(n, key + 0.02) if near is None else self._nodes[near]["a0"]
            x0 = None if near is None else self._nodes[near]["op"].x
            a0 = self._posture_solution(key, start, x0)
            r, op = self._posture(a0, x0)
            p = op.p.copy()
            grads = []   # the argument is affine in (kp, kv): its state gradient at 3 points
            for kp, kv in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)):
                q = self._params(np.zeros(n), kp, kv)
                q[self.eq.param_slices["l_op"]] = p[self.eq.param_slices["l_op"]]
                grads.append(ClipLinearisation(self.pm, op.x, q).gradients)
            grads = [grads[0], grads[1] - grads[0], grads[2] - grads[0]]
            self._nodes[key] = {"a0": a0, "op": op, "grads": grads,
                                "posture_error_deg": float(np.max(np.abs(r))) * POSTURE_SCALE_DEG}
        return self._nodes[key]

    @property
    def gain_names(self) -> list:
        """Names of the gains in theta's order (theta = gains + (c,))."""
        return ["kp", "kv"]

    # --- the linear pilot at theta
    def _full(self, theta) -> tuple:
        """The linear pilot at theta before reduction: (lp, pilot io system, activation
        rows, node); a subclass may build it otherwise (`groups.GroupedTaskPilot`)."""
        return self._model_full(theta)

    def _model_full(self, theta) -> tuple:
        """`_full` from the model's own linearisation at the global gains of theta."""
        kp, kv, c = (float(v) for v in theta)
        nd = self.node(c)
        p = self._params(nd["a0"], kp, kv)
        lp = linear_pilot(self.pm, p, x_start=nd["op"].x)
        sys = linearize_pilot(self.pm, p, inputs=INPUT_NAMES, outputs=OUTPUT_NAMES, lp=lp)
        G0, Gp, Gv = nd["grads"]   # (Pade states of a delay: in G0, whatever the gains)
        return lp, sys, lp.slopes[:, None] * (G0 + kp * Gp + kv * Gv), nd

    def system(self, theta) -> control.StateSpace:
        """The minimal linear pilot at theta with inputs `INPUT_NAMES` and outputs
        `OUTPUT_NAMES` + one activation deviation per muscle.

        Parameters
        ----------
        theta : sequence of float
            (kp, kv, c).

        Returns
        -------
        control.StateSpace
            With `.linear_pilot`, `.a0` and `.node`.
        """
        lp, sys, Ca, nd = self._full(theta)
        A1, B1, C1 = minimal_part(sys.A, sys.B, np.vstack([sys.C, Ca]))
        D1 = np.vstack([sys.D, np.zeros((Ca.shape[0], sys.ninputs))])
        labels = [f"activation_{m}" for m in self.pm.muscle_labels]
        red = control.ss(A1, B1, C1, D1, inputs=INPUT_NAMES, outputs=OUTPUT_NAMES + labels)
        red.linear_pilot, red.a0, red.node, red.full = lp, nd["a0"], nd, sys
        return red

    def gain_directions(self, theta) -> tuple:
        """The full pilot at theta and its derivatives in (kp, kv), activation rows included
        (see `_model_directions`).

        Parameters
        ----------
        theta : sequence of float
            (kp, kv, c).

        Returns
        -------
        tuple
            ((A, B, C, D), [(dA, dB, dC, dD) for kp, kv], nd).
        """
        return self._model_directions(theta)

    def _model_directions(self, theta) -> tuple:
        """`gain_directions` from the model: at a fixed state its Jacobians are affine in
        the gains, so each derivative is the difference of the Jacobians at gain + 1 and at
        gain, same state (`analysis.tasks.gradient`); C and D carry the activation rows."""
        import dataclasses
        lp, sys, Ca, nd = self._model_full(theta)
        zeros = np.zeros((Ca.shape[0], sys.ninputs))
        full = (sys.A, sys.B, np.vstack([sys.C, Ca]), np.vstack([sys.D, zeros]))
        dirs = []
        for name, G in (("kp", nd["grads"][1]), ("kv", nd["grads"][2])):
            points = []
            for q in lp.points:
                q = np.array(q, float)
                q[self.eq.param_slices[name]] += 1.0
                points.append(q)
            s1 = linearize_pilot(self.pm, lp.p, inputs=INPUT_NAMES, outputs=OUTPUT_NAMES,
                                 lp=dataclasses.replace(lp, points=tuple(points)))
            dirs.append((s1.A - sys.A, s1.B - sys.B,
                         np.vstack([s1.C - sys.C, lp.slopes[:, None] * G]),
                         np.vstack([s1.D - sys.D, zeros])))
        return full, dirs, nd

    def cost_and_gradient(self, task: str, theta, weight=None) -> tuple:
        """J of a task at theta and its exact gradient in (kp, kv) (adjoint Lyapunov
        equation, `analysis.tasks.gradient`).

        Parameters
        ----------
        task : {"position", "force", "relax"}
            The task.
        theta : sequence of float
            (kp, kv, c).
        weight : float, optional
            The effort weight (default `CostOptions.weight`).

        Returns
        -------
        tuple
            (J, ndarray [dJ/dkp, dJ/dkv]).
        """
        from pilotbdft.analysis.tasks.gradient import (h2_gradient, output_weights,
                                                       reduced_derivatives)
        _error_key(task)   # an unknown task is refused before any work
        w = self._weight(weight)
        (A, B, C, D), dirs, nd = self.gain_directions(theta)
        (A1, B1, C1), red = reduced_derivatives(A, B, C, [d[:3] for d in dirs], NEUTRAL_TOL)
        W = output_weights(task, self.reference, w, len(self.pm.muscles))
        J, g = h2_gradient((A1, B1, C1, D), self.noise, W,
                           [(*r, d[3]) for r, d in zip(red, dirs)])
        a0 = nd["a0"]
        static = (1.0 if task == "relax" else w) * float(a0 @ a0) / self.reference["effort"]
        return J + static, g

    def terms(self, theta, split=True) -> dict:
        """The cost terms at theta (plain JSON).

        Parameters
        ----------
        theta : sequence of float
            (kp, kv, c).
        split : bool
            Also each disturbance's share of the variances (two more Lyapunov solves).

        Returns
        -------
        dict
            Variances of the stick angle (rad^2) and grip force (N^2), each split by
            disturbance, the static, dynamic and total effort, the posture error and the
            growth rate of the linear pilot.
        """
        sys = self.system(theta)
        cov, _ = lyapunov_variances(sys, self.noise)
        a0 = sys.a0
        static, dynamic = float(a0 @ a0), float(np.trace(cov[2:, 2:]))
        out = {"stick_angle_variance_rad2": float(cov[0, 0]),
               "grip_force_variance_N2": float(cov[1, 1])}
        if split:
            parts = [lyapunov_variances(sys, self.noise[:, [k]])[0] for k in range(2)]
            out.update({"stick_angle_variance_from_accel_rad2": float(parts[0][0, 0]),
                        "stick_angle_variance_from_force_rad2": float(parts[1][0, 0]),
                        "grip_force_variance_from_accel_N2": float(parts[0][1, 1]),
                        "grip_force_variance_from_force_N2": float(parts[1][1, 1])})
        return {**out, "effort_static": static, "effort_dynamic": dynamic,
                "effort": static + dynamic,
                "posture_error_deg": sys.node["posture_error_deg"],
                "growth_rate_per_s": float(sys.linear_pilot.growth_rate)}

    def cost(self, task: str, theta, weight=None) -> float:
        """J of a task at theta: task error and effort, each divided by its value at the
        reference pilot (`REFERENCE`).

        Parameters
        ----------
        task : {"position", "force", "relax"}
            PT: E[stick^2]; FT: E[grip force^2]; RT: effort alone.
        theta : sequence of float
            (kp, kv, c).
        weight : float, optional
            The effort weight (default `CostOptions.weight`).

        Returns
        -------
        float
            The dimensionless cost.
        """
        return cost_of(task, self.terms(theta, split=False), self.reference, self._weight(weight))

    def _weight(self, weight) -> float:
        """The effort weight of a call: `weight`, or the options' when None."""
        return self.options.weight if weight is None else float(weight)

    def curves(self, theta, f_hz) -> dict:
        """BDFT (stick angle per lateral acceleration, rad/(m/s^2)) and admittance (stick
        angle per grip force, rad/N) at theta.

        Parameters
        ----------
        theta : sequence of float
            (kp, kv, c).
        f_hz : array_like
            Frequencies (Hz).

        Returns
        -------
        dict
            Complex responses "bdft" and "admittance".
        """
        H = freqresp(self.system(theta), f_hz)
        return {"bdft": H[0, 0], "admittance": H[0, 1]}


def minimal_part(A, B, C, tol=NEUTRAL_TOL) -> tuple:
    """Split off the neutral subspace (|lambda| <= tol: the model's redundant coordinates)
    by an ordered real Schur form and a Sylvester decoupling (as `statespace.reduce`).

    Parameters
    ----------
    A, B, C : array_like
        The state-space matrices.
    tol : float
        Eigenvalue magnitude (1/s) below which a mode is neutral.

    Returns
    -------
    tuple
        (A1, B1, C1) of the non-neutral part: the same transfer function.

    Examples
    --------
    >>> A1, B1, C1 = minimal_part([[0.0, 1.0], [0.0, -2.0]], [[0.0], [1.0]], [[0.0, 1.0]])
    >>> A1.shape, round(float(A1[0, 0]), 6)
    ((1, 1), -2.0)
    """
    from pilotbdft.analysis.tasks.gradient import triangular_sylvester
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    T, Z, k = sla.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) > tol)
    X = triangular_sylvester(T[:k, :k], T[k:, k:], -T[:k, k:])
    Bz, Cz = Z.T @ B, C @ Z
    return T[:k, :k], Bz[:k] - X @ Bz[k:], Cz[:, :k]


TASK_ERROR = {"position": "stick_angle_variance_rad2", "force": "grip_force_variance_N2",
              "relax": None}


def _error_key(task):
    """The `terms` key of a task's error (None: relax has none); ValueError for an unknown
    task."""
    if task not in TASK_ERROR:
        raise ValueError(f"task must be one of {list(TASK_ERROR)}, got {task!r}")
    return TASK_ERROR[task]


def cost_of(task, terms, reference, weight) -> float:
    """The dimensionless cost of `task` from its terms and the reference pilot's.

    Parameters
    ----------
    task : {"position", "force", "relax"}
        The task.
    terms, reference : dict
        `TaskPilot.terms` at theta and at `REFERENCE`.
    weight : float
        The effort weight w.

    Returns
    -------
    float
        E[error^2] / E_ref[error^2] + w E[sum a^2] / E_ref[sum a^2]; effort alone for relax.

    Examples
    --------
    >>> ref = {"stick_angle_variance_rad2": 2.0, "effort": 0.5}
    >>> cost_of("position", {"stick_angle_variance_rad2": 1.0, "effort": 1.0}, ref, 1.0)
    2.5
    """
    key = _error_key(task)
    effort = terms["effort"] / reference["effort"]
    if key is None:
        return float(effort)
    return float(terms[key] / reference[key] + weight * effort)
