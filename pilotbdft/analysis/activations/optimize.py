"""Initial muscle activations a0 by minimising the chapter's cost, eq. (59):

    J = int_0^T |x(t) - x_d|^2 + (sum_i W_i(t))^2 dt

over a free response that starts with the stick `theta0` off centre (the arm following it
in a consistent pose). x stacks the three joints' rotation vectors (2 vec(q_dev), rad) and
the stick angle; x_d is the reference posture (all zero); W_i is each muscle's work,
eq. (55), a state of the model. Weights q (posture) and p (work) as eq. (58), on the SI
terms (`cost_scaling="si"`, the chapter's "weights set to 1") or on each term divided by a
stated scale (`"normalised"`, see `cost_weights`). With the reflex about the operating
point, l_op = l(x_eq(a0)) is solved with a0 at every evaluation (analysis.operating:
Gauss-Newton on the configuration manifold, warm-started, about a millisecond), and
dl_op/da0 comes from the implicit-function theorem there. The CasADi graphs of J are built
once per model and process and shared by every setting (`_cost_graph`).

Two methods:
* ``nelder-mead``: the chapter's, derivative-free over p with a0 = |sin p|, from a0 = 0.
* ``gradient``: bounded L-BFGS-B (memory of every variable) on a0 in [0, 1] with the
  exact gradient of J from CVODES sensitivities through CasADi, from several starts.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from pilotbdft.bondgraph.memo import memo
from pilotbdft.analysis.equilibrium import configuration_sensitivity
from pilotbdft.analysis.activations.graph import (COST_SCALINGS, GRAPH_LOCK, POSTURE_SCALE,
                                                  _cost_graph, _static_posture, cost_weights,
                                                  posture_vector, smoothed, work_scale)
from pilotbdft.analysis.activations.options import (CostOptions, OptimizeOptions,
                                                    optimizer_settings, with_changes)
from pilotbdft.analysis.operating import (equilibrium_sensitivity, lengths_sensitivity,
                                          operating_point)

__all__ = ["METHODS", "STARTS", "COST_SCALINGS", "POSTURE_SCALE", "OptimResult", "posture_vector",
           "cost_weights", "work_scale", "CostFunction", "optimize_activations",
           "optimize_pilot", "prepare", "smoothed", "GRAPH_LOCK", "CostOptions", "OptimizeOptions",
           "optimizer_settings"]

METHODS = ("gradient", "nelder-mead")
STARTS = ("zero", "static")


@dataclass
class OptimResult:
    """Optimised activations a0 per muscle (labels), the cost J and its breakdown, and how
    the optimiser got there (method, evaluations, history, wall time)."""
    a0: list
    labels: list
    J: float
    method: str
    iterations: int
    evaluations: int
    wall_time_s: float
    posture_error_rad: float
    settings: dict
    history: list = field(default_factory=list)
    breakdown: dict = field(default_factory=dict)   # J_posture, J_work, posture_share
    operating: dict = field(default_factory=dict)   # l_op, activations, share_active

    def to_json(self) -> str:
        """This result as strict JSON text: a0 and the per-muscle operating point keyed by
        muscle label, J at each evaluation under ``J_per_evaluation`` (the object's
        `history`; a file's ``history`` is the run's provenance line), and a ``units``
        map of every number whose key does not name its unit.

        J and its terms are in `io.units.COST_UNITS` of the cost scaling; the weights q, p
        are pure numbers but p of the SI scaling (rad^2/J^2, the same assumption). With
        the "stress" criterion the effort term is likewise counted in the posture term's
        unit (assumption). Tolerances, the clip smoothing, counts and shares are pure
        numbers; the largest state rate is over states of several units (assumption: "1",
        as bdft.nc's equilibrium_max_rate).

        Returns
        -------
        str
            The document (NaN and Infinity written as null).

        Examples
        --------
        >>> r = OptimResult([0.1], ["BIC"], 0.5, "gradient", 3, 4, 1.0, 0.01,
        ...                 {"kp": 0.5, "cost_scaling": "si"}, [0.7, 0.5])
        >>> doc = json.loads(r.to_json())
        >>> doc["a0"], doc["J_per_evaluation"], doc["units"]["J"], "history" in doc
        ({'BIC': 0.1}, [0.7, 0.5], 'rad^2*s', False)
        """
        from pilotbdft.io.files import json_ready, muscle_keyed
        from pilotbdft.io.units import COST_UNITS
        scaling = self.settings.get("cost_scaling", "si")
        doc = asdict(self)
        doc["J_per_evaluation"] = doc.pop("history")
        units = {**dict.fromkeys(("a0", "kp", "kv", "alpha", "q", "rtol", "atol", "starts",
                                  "maxiter", "seed", "smooth_clip", "iterations", "evaluations",
                                  "posture_share", "activations", "share_active",
                                  "equilibrium_max_rate"), "1"),
                 **dict.fromkeys(("J", "J_posture", "J_work", "J_per_evaluation"),
                                 COST_UNITS[scaling]),
                 "p": "rad^2/J^2" if scaling == "si" else "1", "theta0": "rad", "T": "s"}
        doc = muscle_keyed(json_ready({**doc, "units": units}), list(self.labels),
                           ("a0", "activations", "l_op_m"))
        return json.dumps(doc, indent=2, allow_nan=False)


def prepare(pm, slots=(0,), method="gradient", options: OptimizeOptions | None = None,
            **changes):
    """Build, in the calling thread, every CasADi function `optimize_activations` evaluates.

    With these options, on each slot: the cost graphs and the operating-point tools, so
    that calls on several threads only evaluate (CasADi graphs are not built
    concurrently).

    Parameters
    ----------
    pm : PilotModel
        The model (with muscles).
    slots : sequence of int
        The slots (`OptimizeOptions.slot`) to build for.
    method : {"gradient", "nelder-mead"}
        The method the calls will use.
    options : OptimizeOptions, optional
        The options the calls will use (their `slot` is not read).
    **changes
        Fields of `options` to replace; other keywords of `optimize_activations` (kp, kv,
        alpha: one graph serves every setting) are ignored.

    Returns
    -------
    None

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> prepare(build_pilot_model(), method="nelder-mead", T=0.2)
    """
    fields = {f for f in OptimizeOptions.__dataclass_fields__}
    o = with_changes(OptimizeOptions() if options is None else options,
                     {k: v for k, v in changes.items() if k in fields}, "prepare()")
    smooth_clip, start = o.smooth_clip, o.start
    searched = pm   # the model the search evaluates; the result is reported on pm
    if method == "gradient" and smooth_clip and pm.options.smooth_clip is None:
        searched = smoothed(pm, smooth_clip)
    jobs = ((pm, ("f",)), (searched, ("fg",) if method == "gradient" else ("f",)))
    for m, names in jobs:
        for slot in slots:
            cost = CostFunction(m, 0.5, 0.0, 1.0, o.cost(), slot=slot)
            for name in names:
                cost.graph[name]
        warmed = memo(m, "operating_tools", set)
        if start in warmed:   # built for this model already (another slot): 0.3 s saved
            continue
        op = cost.operating_point(np.zeros(cost.n))
        if op.z is not None:
            lengths_sensitivity(m, op)
            if start == "static":
                _static_posture(m)
        warmed.add(start)


class CostFunction:
    """J(a0) and its gradient for fixed kp, kv, alpha.

    One CasADi graph per model and process, shared by every setting (`_cost_graph`).
    With the reflex about the operating point, l_op = l(x_eq(a0)) is part of J's
    dependence on a0: each evaluation solves the operating point (Gauss-Newton on the
    configuration manifold, warm-started from the previous one) and the gradient adds
    (dl_op/da0)^T dJ/dl_op, with dl_op/da0 from the implicit-function theorem at the
    equilibrium (`operating.lengths_sensitivity`).

    Parameters
    ----------
    pm : PilotModel
        The model (with muscles).
    kp, kv : float
        Reflex gains (eq. 57).
    alpha : float
        Factor on the passive stiffness and damping of the alpha joints.
    cost : CostOptions, optional
        The free response, weights, tolerances and effort criterion of J.
    slot : int
        Which independent copy of the functions to use (one per thread evaluating at
        the same time).
    pilot : PilotModel, optional
        Another pilot, when pm's data-file quantities are symbolic (a population's shared
        model): its own numeric model, for its quantities, poses and weights; J's
        functions are then pm's, shared by every pilot (`activations.shared`).
    **changes
        Fields of `cost` to replace, e.g. ``T=2.0``.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> J = CostFunction(build_pilot_model(), kp=0.5, T=0.2)
    >>> J.n, J.settings["T"]
    (16, 0.2)
    """

    def __init__(self, pm, kp=0.0, kv=0.0, alpha=1.0, cost: CostOptions | None = None, slot=0,
                 pilot=None, **changes):
        c = with_changes(CostOptions() if cost is None else cost, changes, "CostFunction()")
        theta0, T, q, p, criterion, cost_scaling = (c.theta0, c.T, c.q, c.p, c.criterion,
                                                    c.cost_scaling)
        eq = pm.equations()
        self.pm, self.eq, self.T = pm, eq, float(T)
        self.n = len(pm.muscles)
        if self.n == 0:
            raise ValueError("the model has no muscles to optimise")
        self.weights = np.array(cost_weights(pm if pilot is None else pilot, cost_scaling, q, p))
        values, self._x_eq = {}, None
        if pilot is None:
            self.graph = _cost_graph(pm, theta0, T, c.rtol, c.atol, criterion, self.weights, slot)
        else:   # one graph for every pilot; this pilot's numbers bound to it
            from pilotbdft.analysis.activations.shared import pilot_values, shared_cost_graph
            values = pilot_values(pm, pilot)
            self._x_eq = eq.state_vector(pilot.initial_state(0.0))   # its operating point's start
            own = pilot if pm.options.smooth_clip is None else smoothed(pilot, pm.options.smooth_clip)
            self.graph = shared_cost_graph(pm, theta0, T, c.rtol, c.atol, criterion,
                                           (self.weights, slot)).bind(
                (eq.param_vector(values), eq.state_vector(pilot.initial_state(theta0))),
                lambda: _cost_graph(own, theta0, T, c.rtol, c.atol, criterion, self.weights, slot))
        self.x0 = self.graph.x0
        self.base = eq.param_vector({"kp": kp, "kv": kv, "alpha": alpha, **values})
        if not self.graph.holds(self.base):
            raise ValueError("the model's linear invariants do not hold at these settings")
        self.sa, self.sl = eq.param_slices["a0"], eq.param_slices["l_op"]
        self.l_default = eq.p_default[self.sl].copy()
        # with kp = kv = 0 the reflex is off and l_op has no effect: no solve needed
        self._reflex_about_op = pm.reflex_reference == "operating_point" and (kp != 0 or kv != 0)
        self._last = None
        self.evaluations = 0
        self.adjoint_failures = 0
        self.settings = dict(kp=kp, kv=kv, alpha=alpha, theta0=theta0, T=T, q=q, p=p,
                             criterion=criterion, cost_scaling=cost_scaling)

    def operating_point(self, a0):
        """The operating point for a0 (warm-started from the previous one)."""
        p = self.base.copy()
        p[self.sa] = a0
        op = operating_point(self.pm, p, self._x_eq)
        self._x_eq = op.x
        return op

    def reflex_lengths(self, a0):
        """l_op for a0: the equilibrium lengths (operating-point reading) or the fixed ones."""
        if not self._reflex_about_op:
            return self.l_default
        return self.operating_point(a0).l_op

    def params(self, a0, l_op=None):
        """The full parameter vector for a0 (and l_op, default: as the reading requires)."""
        p = self.base.copy()
        p[self.sa] = a0
        p[self.sl] = self.reflex_lengths(a0) if l_op is None else l_op
        return p

    def __call__(self, a0):
        self.evaluations += 1
        return float(self.graph["f"](self.params(np.asarray(a0, float)))[0])

    def _free_response(self, a0):
        """(J, terms, x(T)) of the free response for a0; the last one is kept, as the
        report of an optimum asks for its terms and its end state (one integration, on
        CasADi's VM: ~0.16 s on the pilot)."""
        a0 = np.asarray(a0, float)
        if self._last is None or not np.array_equal(self._last[0], a0):
            self._last = (a0.copy(), self.graph["f"](self.params(a0)))
        return self._last[1]

    def breakdown(self, a0) -> dict:
        """The two terms of J (weighted) and their shares."""
        terms = np.array(self._free_response(a0)[1]).ravel() * self.weights
        total = float(terms.sum())
        return {"J": total, "J_posture": float(terms[0]), "J_work": float(terms[1]),
                "posture_share": float(terms[0] / total) if total > 0 else float("nan")}

    def value_and_grad(self, a0):
        """Adjoint sensitivities; if the backward solve fails (near a kink of the
        activation clip), again with the forward trajectory interpolated by polynomials
        (0.5 s), and only if that fails too by forward sensitivities (30 s)."""
        self.evaluations += 1
        a0 = np.asarray(a0, float)
        op = self.operating_point(a0) if self._reflex_about_op else None
        pv = self.params(a0, self.l_default if op is None else op.l_op)
        try:
            J, g = self.graph["fg"](pv)
        except RuntimeError:
            self.adjoint_failures += 1
            J, g = self._retried(pv)
        g = np.array(g).ravel()
        grad = g[self.sa]
        if op is not None:   # total derivative through l_op(a0)
            grad = grad + self._dl_da0(op).T @ g[self.sl]
        return float(J), grad

    def _retried(self, pv):
        try:
            return self.graph["fg_polynomial"](pv)
        except RuntimeError:
            return self.graph["fg_forward"](pv)

    def _dl_da0(self, op):
        if op.z is not None:
            return lengths_sensitivity(self.pm, op, "a0")
        S = equilibrium_sensitivity(self.eq, op.x, _kp_off(self.eq, op.p), "a0")  # off the manifold
        rows = []
        for mu in self.pm.muscles:
            sl = self.eq.state_slices[mu["PE"].name]
            q = op.x[sl]
            rows.append(q / np.linalg.norm(q) @ S[sl])
        return np.array(rows)

    def static_start(self, a0=None):
        """a0 in [0, 1] that minimises the static part of J, T |posture(x_eq(a0))|^2: the
        posture held at the operating point over the whole horizon (82-99 % of J at the
        default settings' optima), by bounded Gauss-Newton on the 10 posture residuals with
        their exact Jacobian (IFT on the 7 x 7 force balance). Milliseconds per step; None
        off the configuration manifold."""
        from scipy.optimize import least_squares
        a0 = np.zeros(self.n) if a0 is None else np.asarray(a0, float)
        if self.operating_point(a0).z is None:
            return None
        fn, memo = _static_posture(self.pm), {}

        def parts(a):
            if not np.array_equal(memo.get("a"), a):
                op = self.operating_point(a)
                p0 = _kp_off(self.eq, op.p)
                r, Rz, Rp = (np.array(v) for v in fn(op.z, p0))
                dz = configuration_sensitivity(self.pm, op.z, p0, "a0")
                memo.update(a=a.copy(), r=r.ravel(), J=Rz @ dz + Rp[:, self.sa])
            return memo
        sol = least_squares(lambda a: parts(a)["r"], a0, jac=lambda a: parts(a)["J"],
                            bounds=(0.0, 1.0), method="trf", xtol=1e-10, ftol=1e-10)
        return np.clip(sol.x, 0.0, 1.0)

    def posture_error(self, a0):
        xT = np.array(self._free_response(a0)[2]).ravel()
        return float(np.linalg.norm(posture_vector(self.pm, xT)))


def _kp_off(eq, p):
    p = np.array(p, float)
    for k in ("kp", "kv"):
        p[eq.param_slices[k]] = 0.0
    return p


def optimize_activations(pm, method="gradient", kp=0.0, kv=0.0, alpha=1.0,
                         options: OptimizeOptions | None = None, callback=None,
                         **changes) -> OptimResult:
    """Minimise J of eq. (59) over the activations a0.

    The gradient method runs on a copy of the model whose activation clip is smoothed
    (softplus, width `smooth_clip`) so the sensitivities exist everywhere; the reported
    J, its breakdown and the operating point are those of the model given (hard clip).

    Parameters
    ----------
    pm : PilotModel
        The model (with muscles).
    method : {"gradient", "nelder-mead"}
        Bounded L-BFGS-B on a0 in [0, 1] with J's exact gradient, from `starts` starts;
        or the chapter's derivative-free search over p with a0 = |sin p|, from a0 = 0.
    kp, kv : float
        Reflex gains (eq. 57).
    alpha : float
        Factor on the passive stiffness and damping of the alpha joints.
    options : OptimizeOptions, optional
        J's free response and criterion, starts, iterations, seed, smoothing, first
        start, slot (default `OptimizeOptions()`).
    callback : callable, optional
        Called as callback(evaluation, J) after each evaluation of J.
    **changes
        Fields of `options` to replace, e.g. ``T=2.0, maxiter=50``.

    Returns
    -------
    OptimResult
        a0 per muscle, J and its breakdown, the operating point, and how the optimiser
        got there.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> res = optimize_activations(build_pilot_model(), kp=0.5, T=0.2, maxiter=1)
    >>> len(res.a0), res.method, all(0 <= a <= 1 for a in res.a0)
    (16, 'gradient', True)
    """
    o = with_changes(OptimizeOptions() if options is None else options, changes,
                     "optimize_activations()")
    return _optimize(pm, method, (kp, kv, alpha), o, callback)


def optimize_pilot(pm, pilot, method="gradient", kp=0.0, kv=0.0, alpha=1.0, options=None):
    """Minimise J of eq. (59) over a0 for another pilot on the symbolic model pm.

    As `optimize_activations` on the pilot's own model, but J's functions are
    pm's (and those of its smoothed copy), built and compiled once for every pilot.

    Parameters
    ----------
    pm : PilotModel
        A model whose data-file quantities are symbolic (``symbolic="all"``), with the
        reflex read about the operating point.
    pilot : PilotModel
        The pilot's own numeric model (its quantities, poses and cost weights).
    method : {"gradient", "nelder-mead"}
        As in `optimize_activations`.
    kp, kv : float
        Reflex gains (eq. 57).
    alpha : float
        Factor on the passive stiffness and damping of the alpha joints.
    options : OptimizeOptions, optional
        As in `optimize_activations` (the "work" criterion only).

    Returns
    -------
    OptimResult
        The pilot's optimised a0, J and its breakdown.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> res = optimize_pilot(build_pilot_model(symbolic="all"), build_pilot_model(), kp=0.5,
    ...                      options=OptimizeOptions(T=0.2, maxiter=1))
    >>> len(res.a0), all(0 <= a <= 1 for a in res.a0)
    (16, True)
    """
    return _optimize(pm, method, (kp, kv, alpha), options or OptimizeOptions(), pilot=pilot)


def _optimize(pm, method, reflex, o: OptimizeOptions, callback=None, pilot=None):
    """`optimize_activations` (reflex: kp, kv, alpha), or with `pilot` another pilot on
    the symbolic model pm (`optimize_pilot`)."""
    kp, kv, alpha = reflex
    starts, maxiter, seed, smooth_clip, start, slot = (o.starts, o.maxiter, o.seed,
                                                        o.smooth_clip, o.start, o.slot)
    from scipy.optimize import (minimize)   # here: a rerun reading a0 from the store needs none of it
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    pm_given = pm
    if method == "gradient" and smooth_clip and pm.options.smooth_clip is None:
        pm = smoothed(pm, smooth_clip)
    cost = CostFunction(pm, kp, kv, alpha, o.cost(), slot=slot, pilot=pilot)
    tic = time.perf_counter()
    history = []
    if method == "nelder-mead":
        def fun(pp):
            J = cost(np.abs(np.sin(pp)))
            history.append(J)
            if callback:
                callback(len(history), J)
            return J
        sol = minimize(fun, np.zeros(cost.n), method="Nelder-Mead",
                       options={"maxfev": maxiter * cost.n, "xatol": 1e-4, "fatol": 1e-10,
                                "adaptive": True})
        best, J, nit = np.abs(np.sin(sol.x)), float(sol.fun), int(sol.nit)
    else:
        rng = np.random.default_rng(seed)
        first = cost.static_start() if start == "static" else None
        x_starts = [np.zeros(cost.n) if first is None else first, np.full(cost.n, 0.05)]
        x_starts += [rng.uniform(0, 0.3, cost.n) for _ in range(max(0, starts - 2))]
        best, J, nit = None, np.inf, 0

        def fg(a):
            val, g = cost.value_and_grad(a)
            history.append(val)
            if callback:
                callback(len(history), val)
            return val, g
        for xs in x_starts[:max(1, starts)]:
            sol = minimize(fg, xs, jac=True, method="L-BFGS-B", bounds=[(0, 1)] * cost.n,
                           options={"maxiter": maxiter, "ftol": 1e-12, "gtol": 1e-9,
                                    "maxcor": max(10, cost.n)})   # kp=1.25, alpha=5: 31 evaluations, 42 with m=10
            nit += int(sol.nit)
            if sol.fun < J:
                best, J = np.clip(sol.x, 0, 1), float(sol.fun)
    if method == "gradient" and cost.pm is not pm_given:
        cost_final = CostFunction(pm_given, kp, kv, alpha, o.cost(), slot=slot, pilot=pilot)
    else:
        cost_final = cost
    parts = cost_final.breakdown(best)
    op = cost_final.operating_point(best)
    operating = {"l_op_m": op.l_op.tolist(), "activations": op.activations.tolist(),
                 "share_active": op.share_active, "reading": op.reading,
                 "equilibrium_max_rate": op.rate}
    return OptimResult([float(v) for v in best], pm.muscle_labels, parts["J"], method, nit,
                       cost.evaluations, time.perf_counter() - tic, cost_final.posture_error(best),
                       cost.settings, history, parts, operating)


