"""The CasADi graphs of the activation optimiser's cost J (eq. 59), built once per model
and process and shared by every setting (`_cost_graph`), and the posture vector x of
J's posture term. `optimize` evaluates them."""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from pilotbdft.bondgraph.memo import memo
from pilotbdft.bondgraph.reduction import reduce_states
from pilotbdft.analysis.compiled import free_integrator, with_adjoint

__all__ = ["posture_vector", "cost_terms", "cost_weights", "work_scale", "smoothed",
           "adjoint_cost", "COST_SCALINGS", "POSTURE_SCALE", "GRAPH_LOCK", "SOLVER", "built_once"]


def posture_vector(pm, x):
    """Joint rotation vectors (shoulder, elbow, wrist; rad) and the stick angle from x."""
    eq = pm.equations()
    parts = []
    for name in ("shoulder", "elbow", "wrist"):
        sl = eq.state_slices[pm.joint_springs[name].name]
        q = x[sl]
        parts.append(2 * q[1:4])
    parts.append(x[eq.state_slices[pm.stick_state]])
    return ca.vertcat(*parts) if isinstance(x, (ca.SX, ca.MX)) else np.concatenate(parts)


def cost_terms(pm, criterion="work"):
    """The integrands of J's two terms in the model's states: posture |x - x_d|^2 and
    effort, (sum of muscle work)^2 (eq. 59) or the sum of squared muscle stress.

    Parameters
    ----------
    pm : PilotModel
        The model (with muscles).
    criterion : {"work", "stress"}
        The effort term.

    Returns
    -------
    casadi.SX
        (posture, effort), in the model's states (and outputs' parameters).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> cost_terms(build_pilot_model()).shape
    (2, 1)
    """
    eq = pm.equations()
    x = eq.x
    work = ca.vertcat(*[x[eq.state_slices[mu["work"].name]] for mu in pm.muscles])
    if criterion == "work":      # eq. (59)
        effort = ca.sum1(work) ** 2
    elif criterion == "stress":  # muscle stress ~ tension / f0 (f0 ~ PCSA x specific tension)
        effort = ca.sum1(ca.vertcat(*[(eq.outputs[f"{mu['name']}.tension"] / mu["muscle"].f0) ** 2
                                      for mu in pm.muscles]))
    else:
        raise ValueError(f"criterion must be 'work' or 'stress', got {criterion!r}")
    return ca.vertcat(ca.sumsqr(posture_vector(pm, x)), effort)  # posture, effort


def _cost_graph(pm, theta0, T, rtol, atol, criterion, weights, slot=0):
    """The CasADi functions of J for a model, built once per process and kept on the model
    (`slot`: an independent copy, for evaluation on another thread). Each takes the full
    parameter vector, so kp, kv, alpha, a0 and l_op are all inputs and one graph serves
    every setting; the derivative functions are built on first use."""
    key = (float(theta0), float(T), float(rtol), float(atol), criterion, tuple(weights), slot)
    cache = memo(pm, "cost", dict)
    if key not in cache:
        cache[key] = _CostGraph(pm, theta0, T, rtol, atol, criterion, weights)
    return cache[key]


class _CostGraph:
    """J(p) = w . [int |x - x_d|^2 dt, int effort dt] of the free response from the
    stick `theta0` off centre, with lazily built value, adjoint and forward functions."""

    def __init__(self, pm, theta0, T, rtol, atol, criterion, weights):
        eq = pm.equations()
        terms = cost_terms(pm, criterion)
        self.eq, self.T, self.rtol, self.atol = eq, float(T), rtol, atol
        self.x0 = eq.state_vector(pm.initial_state(theta0))
        self.w = ca.DM(np.asarray(weights, float))
        self._fns = {}
        # integrate without the linear invariants (104 -> 64 states on the pilot): the same
        # trajectory, 1.4x cheaper per evaluation with adjoints; found once per model and
        # start (~0.3 s), shared by every slot (expressions only: each builds its functions)
        cache = memo(pm, "cost", dict)
        key = ("reduction", self.x0.tobytes())
        if key not in cache:
            cache[key] = reduce_states(eq, eq.p_default, self.x0)
        self.reduction = cache[key]
        self._expand = _expansion(self.reduction)
        self.terms = ca.substitute(terms, eq.x, self._expand(self.reduction.x,
                                                             self.reduction.p[eq.p.numel():]))

    def holds(self, pvec) -> bool:
        """Whether the eliminated relations hold at the parameter vector pvec."""
        return self.reduction.invariants.holds(self.eq, pvec, self.x0)

    def _integrator(self, forward_ad=False, interpolation=None, native=False):
        """CVODES on the reduced model, its start and the invariants' values c."""
        red = self.reduction
        F = free_integrator(red, np.array([0.0, self.T]), self.rtol, self.atol,
                            quadrature=self.terms, forward_ad=forward_ad,
                            interpolation=interpolation, native=native, **SOLVER)
        return F, red.reduce_state(self.x0), ca.DM(red.invariants.values(self.x0))

    def _integrate(self, forward_ad=False, interpolation=None, native=False):
        F, x0, c = self._integrator(forward_ad, interpolation, native)
        p = ca.MX.sym("p", self.eq.p.numel())
        sol = F(x0=x0, p=ca.vertcat(p, c))
        return p, {"qf": sol["qf"], "xf": self._expand(sol["xf"], c)}

    def __getitem__(self, name):
        """"f": p -> (J, terms, x(T)); "fg": p -> (J, dJ/dp) by adjoint sensitivities
        (`adjoint_cost`);
        "fg_polynomial": the same with the forward trajectory interpolated by polynomials in
        the backward solve; "fg_forward": the same by forward sensitivities."""
        return built_once(self._fns, name, lambda: self._build(name))

    def _build(self, name):
        if name in ("fg", "fg_polynomial"):
            F, x0, c = self._integrator(interpolation="polynomial" if name == "fg_polynomial"
                                        else None, native=True)
            return adjoint_cost(F, self.w, self.eq.p.numel(), lambda p: (x0, ca.vertcat(p, c)))
        p, sol = self._integrate(forward_ad=name == "fg_forward",
                                 interpolation="polynomial" if name == "fg_polynomial" else None,
                                 native=name in ("fg", "fg_polynomial"))
        J = ca.dot(self.w, sol["qf"])
        if name == "f":
            return ca.Function("J", [p], [J, sol["qf"], sol["xf"]])
        return ca.Function("J_grad_fwd", [p], [J, ca.jacobian(J, p).T])


def adjoint_cost(F, w, n_p, arguments):
    """p -> (J, dJ/dp): J = w . qf of the integrator F, its gradient by F's adjoint
    integrator (`compiled.with_adjoint`), each called from Python.

    The same numbers as an MX graph of F and its gradient, which solves F, then calls the
    adjoint integrator inside its reverse node; but a failed solve raises without CasADi
    printing that inner call's inputs on stderr.

    Parameters
    ----------
    F : casadi.Function
        A CVODES integrator with a quadrature (`compiled.free_integrator`).
    w : casadi.DM
        The weights of the quadratures in J.
    n_p : int
        How many of F's parameters, from the first, are the p of the gradient; the rest
        must not depend on p.
    arguments : callable
        ``arguments(*p) -> (x0, p_F)``: F's start and parameters.

    Returns
    -------
    callable
        ``J_grad(*p) -> (J, dJ/dp)``, as casadi.DM.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from pilotbdft.analysis.compiled import free_integrator
    >>> t, x, u, k = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("k")
    >>> eq = SimpleNamespace(t=t, x=x, u=u, p=k, xdot=-k * x)
    >>> F = free_integrator(eq, [0.0, 1.0], 1e-10, 1e-12, quadrature=x)
    >>> J, g = adjoint_cost(F, ca.DM(1.0), 1, lambda k: (1.0, k))(1.0)   # (1 - e^-k) / k
    >>> round(float(J), 6), round(float(g), 6)                          # and its slope
    (0.632121, -0.264241)
    """
    A = with_adjoint(F)

    def J_grad(*p):
        x0, p_F = arguments(*p)
        J = ca.dot(w, F(x0=x0, p=p_F)["qf"])
        return J, A(x0=x0, p=p_F, adj_qf=w)["adj_p"][:n_p]
    return J_grad


COST_SCALINGS = ("si", "normalised")
POSTURE_SCALE = np.radians(1.0)   # rad; assumption: a 1 deg posture error is "noticeable"


def cost_weights(pm, cost_scaling="si", q=1.0, p=1.0, posture_scale=POSTURE_SCALE):
    """Weights (posture, work) of J.

    "si": eq. (59) as printed, q and p on the SI terms. "normalised": each term divided by
    the square of a stated scale, so that a posture error of `posture_scale` (rad) costs as
    much as a total muscle work equal to the work of lifting the arm's weight through that
    angle, W_s = (m_humerus + m_forearm) g |shoulder-wrist| posture_scale (J).

    Parameters
    ----------
    pm : PilotModel
        The model (its masses and posture, for "normalised").
    cost_scaling : {"si", "normalised"}
        The scaling of the two terms.
    q, p : float
        Eq. (58)'s weights on posture and work.
    posture_scale : float
        The posture error of the normalised scaling, rad.

    Returns
    -------
    tuple of float
        (posture weight, work weight).

    Examples
    --------
    >>> cost_weights(None, "si", q=2.0)
    (2.0, 1.0)
    """
    if cost_scaling == "si":
        return float(q), float(p)
    if cost_scaling != "normalised":
        raise ValueError(f"cost_scaling must be one of {COST_SCALINGS}, got {cost_scaling!r}")
    return float(q) / posture_scale ** 2, float(p) / work_scale(pm, posture_scale) ** 2


def work_scale(pm, posture_scale=POSTURE_SCALE) -> float:
    """W_s of the normalised cost: the arm's weight lifted through posture_scale.

    Parameters
    ----------
    pm : PilotModel
        The model (humerus and forearm masses, shoulder and wrist).
    posture_scale : float
        The angle, rad.

    Returns
    -------
    float
        W_s, J.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> round(work_scale(build_pilot_model()), 3)   # 3.34 kg, 9.81 m/s^2, 0.453 m, 1 deg
    0.259
    """
    par = pm.params
    mass = par.bodies["humerus"].mass + par.bodies["forearm"].mass
    reach = float(np.linalg.norm(np.asarray(par.posture.wrist) - np.asarray(par.posture.shoulder)))
    return float(mass * np.linalg.norm(par.gravity) * reach * posture_scale)


def smoothed(pm, width):
    """The model with its activation clip smoothed (softplus of `width`), built once per
    model and kept on it.

    Parameters
    ----------
    pm : PilotModel
        The model; its copy has every other model option of pm (`PilotModel.rebuild`) and
        shares its solved initial poses, since the clip does not change the geometry.
    width : float
        The softplus width of the smoothed clip.

    Returns
    -------
    PilotModel
        The smoothed copy (the same one on every call).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> smoothed(pm, 1e-3) is smoothed(pm, 1e-3)
    True
    """
    def make():
        model = pm.rebuild(smooth_clip=width)
        # the clip does not change the geometry: share the solved initial poses
        memo(model, "poses", lambda: memo(pm, "poses", dict))
        return model
    return memo(pm, ("smoothed", width), make)


GRAPH_LOCK = threading.RLock()   # held while CasADi graphs are built (never on two threads)


def built_once(store: dict, key, build):
    """``store[key]``, made by ``build()`` under GRAPH_LOCK the first time it is asked for.

    CasADi graphs must not be built on two threads at once; a value already built is read
    without the lock, which another thread may hold for long.

    Parameters
    ----------
    store : dict
        Where built values are kept.
    key : hashable
        The value's name in `store`.
    build : callable
        Makes the value (called at most once per key and store).

    Returns
    -------
    object
        The kept value.

    Examples
    --------
    >>> kept = {}
    >>> built_once(kept, "f", lambda: "graph"), built_once(kept, "f", lambda: 1 / 0)
    ('graph', 'graph')
    """
    value = store.get(key)
    if value is None:
        with GRAPH_LOCK:
            if key not in store:
                store[key] = build()
            value = store[key]
    return value
# CVODES for J: dense LU at 64 states (1.1-1.5x faster per evaluation with adjoints than
# sparse LU; J as before to 1e-12, dJ/da0 to 2e-6, below the integrator's own error)
SOLVER = {"linear_solver": "lapacklu"}


def _expansion(red):
    """(x_r, c) -> the full state (x_K = x_r, x_E = c - M x_r) for symbolic arguments."""
    inv, n = red.invariants, red.full.nx
    keep = ca.DM(ca.Sparsity.triplet(n, inv.kept.size, inv.kept.tolist(),
                                     list(range(inv.kept.size))), 1.0)
    elim = ca.DM(ca.Sparsity.triplet(n, inv.count, inv.eliminated.tolist(),
                                     list(range(inv.count))), 1.0)
    M = ca.DM(inv.M)
    return lambda xr, c: ca.mtimes(keep, xr) + ca.mtimes(elim, c - ca.mtimes(M, xr))


def _static_posture(pm):
    """posture(x(z, p)) at rest and its Jacobians in z and p, built once per model."""
    from pilotbdft.pilot.configuration import CONFIG_SIZE, state_map

    def build():
        eq = pm.equations()
        z = ca.SX.sym("z", CONFIG_SIZE)
        r = posture_vector(pm, state_map(pm)(z, eq.p))
        return ca.Function("static_posture", [z, eq.p],
                           [r, ca.jacobian(r, z), ca.jacobian(r, eq.p)])
    return built_once(memo(pm, "cost", dict), "static", build)
