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

__all__ = ["posture_vector", "cost_terms", "GRAPH_LOCK", "SOLVER"]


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
        fn = self._fns.get(name)   # built: no lock (another thread may hold it for long)
        if fn is None:
            with GRAPH_LOCK:   # CasADi graphs must not be built on two threads at once
                if name not in self._fns:
                    self._fns[name] = self._build(name)
                fn = self._fns[name]
        return fn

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
    """p -> (J, dJ/dp), J = w . qf of the integrator F and its gradient by F's adjoint
    integrator (`compiled.with_adjoint`), each called from Python at ``x0, p_F =
    arguments(p)``; p is the first n_p entries of F's parameters, and the rest do not
    depend on p. The same numbers as an MX graph of F and its gradient, which solves F,
    then calls the adjoint integrator inside its reverse node; but a failed solve raises
    without CasADi printing that inner call's inputs on stderr."""
    A = with_adjoint(F)

    def J_grad(*p):
        x0, p_F = arguments(*p)
        J = ca.dot(w, F(x0=x0, p=p_F)["qf"])
        return J, A(x0=x0, p=p_F, adj_qf=w)["adj_p"][:n_p]
    return J_grad


GRAPH_LOCK = threading.RLock()   # held while CasADi graphs are built (never on two threads)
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
    cache = memo(pm, "cost", dict)
    if "static" in cache:
        return cache["static"]
    with GRAPH_LOCK:
        if "static" not in cache:
            eq = pm.equations()
            z = ca.SX.sym("z", CONFIG_SIZE)
            r = posture_vector(pm, state_map(pm)(z, eq.p))
            cache["static"] = ca.Function("static_posture", [z, eq.p],
                                          [r, ca.jacobian(r, z), ca.jacobian(r, eq.p)])
    return cache["static"]
