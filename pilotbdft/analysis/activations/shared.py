"""The cost J of eq. (59) for many pilots on one symbolic model (issue 31, part 3).

A model whose data-file quantities are CasADi parameters (``build_pilot_model(symbolic=
"all")``) serves every pilot of a population: a pilot is the values of those parameters.
J's graph on its own model (`graph._CostGraph`) bakes in two things of one pilot: the
start x0 of the free response (the pose that follows the stick `theta0` off centre) and
the linear-invariant reduction it integrates (104 -> 64 states: x_E = c - M x_K), whose
matrix M depends on the pilot's geometry (a muscle point's velocity is a combination of
its body's points' velocities, with coefficients from the attachment points). Here both
are inputs: x0 and the nonzeros of M (on the base pilot's pattern) are arguments of J's
functions, found per pilot in numbers (its pose, `reduction.linear_invariants`, 0.2 s),
so one CVODES oracle, and one native adjoint library (keyed by that oracle), serves every
pilot: per pilot only numbers change.

`PilotCost.bind` gives the graph of one pilot with the interface of `_CostGraph`
(``graph["f"](p)``, ``graph["fg"](p)``, ``x0``, ``holds``), so `optimize.CostFunction`
evaluates it as it evaluates its own.
"""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

from pilotbdft.bondgraph.memo import memo
from pilotbdft.bondgraph.reduction import linear_invariants
from pilotbdft.analysis.compiled import free_integrator
from pilotbdft.analysis.activations.graph import SOLVER, adjoint_cost, built_once, cost_terms

__all__ = ["shared_cost_graph", "pilot_values", "NotShareable", "M_NOISE"]

# entries of a fitted M below this are the fit's round-off: measured at most 7e-11 on
# sampled pilots (probe of 4 ANSUR pilots, 2026-12-24), real entries at least 4e-6
M_NOISE = 1e-8


class NotShareable(ValueError):
    """This pilot, or this cost, cannot run on the shared model (its own model can)."""


def pilot_values(pm, pilot) -> dict:
    """The values of the symbolic model pm's parameters that make it `pilot`.

    Parameters
    ----------
    pm : PilotModel
        A model whose data-file quantities are symbolic (``symbolic="all"``).
    pilot : PilotModel
        The pilot's own (numeric) model, built from its PilotParams.

    Returns
    -------
    dict
        Its data-file quantities by path (`pilot.symbolic.model_quantities`).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> v = pilot_values(build_pilot_model(symbolic="all"), build_pilot_model())
    >>> float(v["gravity"][2]) != 0 or float(v["gravity"][1]) != 0
    True
    """
    from pilotbdft.pilot.symbolic import model_quantities
    values = model_quantities(pilot.params)
    if set(values) != set(pm.symbolic_paths):
        raise NotShareable("the pilot's data-file quantities are not the symbolic parameters of "
                         "the shared model (build it with symbolic='all')")
    if pm.reflex_reference != "operating_point":
        raise NotShareable("a shared model needs the reflex read about the operating point "
                         "(the other reading's l_op are the base pilot's numbers)")
    return values


def shared_cost_graph(pm, theta0, T, rtol, atol, criterion, weights_slot):
    """J's functions of every pilot of the symbolic model pm, built once per process and
    kept on the model (`weights_slot`: (weights, slot) as in `graph._cost_graph`)."""
    weights, slot = weights_slot
    if criterion != "work":   # the stress criterion divides by the base pilot's f0 numbers
        raise NotShareable("a shared model's J takes the work criterion only")
    key = ("shared", float(theta0), float(T), float(rtol), float(atol), criterion,
           tuple(weights), slot)
    cache = memo(pm, "cost", dict)
    if key not in cache:
        cache[key] = PilotCost(pm, theta0, T, (rtol, atol), criterion, weights)
    return cache[key]


class PilotCost:
    """J(p, x0, m) = w . [int |x - x_d|^2 dt, int effort dt] of the free response from x0,
    integrated on the reduced states with M's nonzeros m (the base pilot's pattern) and
    the conserved values c = x0_E + M x0_K. Functions are built lazily."""

    def __init__(self, pm, theta0, T, tolerances, criterion, weights):
        eq = pm.equations()
        self.eq, self.T, (self.rtol, self.atol) = eq, float(T), tolerances
        self.theta0 = float(theta0)
        self.w = ca.DM(np.asarray(weights, float))
        x_base = eq.state_vector(pm.initial_state(theta0))   # the base pilot: the pattern
        inv = linear_invariants(eq, np.asarray(eq.p_default, float), x_base)
        self.kept, self.elim = inv.kept, inv.eliminated
        rows, cols = np.nonzero(np.abs(inv.M) > M_NOISE)
        self.sparsity = ca.Sparsity.triplet(inv.count, inv.kept.size, rows.tolist(), cols.tolist())
        self.rows, self.cols = (np.asarray(v, int) for v in self.sparsity.get_triplet())
        xs = [eq.x[int(j)] for j in range(eq.nx)]
        x_k = ca.vertcat(*[xs[j] for j in self.kept])
        x_e = ca.vertcat(*[xs[j] for j in self.elim])
        c = ca.SX.sym("c", inv.count)
        m = ca.SX.sym("m", self.sparsity.nnz())
        x_e_of = c - ca.mtimes(ca.SX(self.sparsity, m), x_k)
        xdot_k = ca.vertcat(*[eq.xdot[int(j)] for j in self.kept])
        xdot_k = ca.substitute(xdot_k, x_e, x_e_of)
        full = ca.SX.zeros(eq.nx)
        full[self.kept.tolist()] = x_k
        full[self.elim.tolist()] = x_e_of
        terms = ca.substitute(cost_terms(pm, criterion), eq.x, full)
        self.reduced = SimpleNamespace(t=eq.t, x=x_k, u=eq.u, p=ca.vertcat(eq.p, c, m),
                                       xdot=xdot_k)
        self.terms = terms
        self._fns = {}

    def bind(self, values_pose, own=None) -> "BoundCost":
        """The graph of one pilot: (p_data, x0) its data-file parameter vector (kp, kv,
        alpha, a0 at their defaults) and its start state; `own()` its own model's graph
        (`graph._cost_graph`), for the last fallback only."""
        p_data, x0 = (np.asarray(v, float) for v in values_pose)
        inv = linear_invariants(self.eq, p_data, x0)
        off = np.abs(inv.M).copy()
        if not (np.array_equal(inv.kept, self.kept) and np.array_equal(inv.eliminated, self.elim)):
            raise NotShareable("the pilot's linear invariants differ from the shared model's")
        off[self.rows, self.cols] = 0.0
        if off.max(initial=0.0) > M_NOISE:
            raise NotShareable("the pilot's reduction has entries off the shared model's pattern")
        return BoundCost(self, inv, x0, own)

    def __getitem__(self, name):
        """As `graph._CostGraph`, with (p, x0, m) for p."""
        return built_once(self._fns, name, lambda: self._build(name))

    def _build(self, name):
        F = free_integrator(self.reduced, np.array([0.0, self.T]), self.rtol, self.atol,
                            quadrature=self.terms, forward_ad=name == "fg_forward",
                            interpolation="polynomial" if name == "fg_polynomial" else None,
                            native=name in ("fg", "fg_polynomial"), **SOLVER)
        p = ca.MX.sym("p", self.eq.p.numel())
        x0 = ca.MX.sym("x0", self.eq.nx)
        m = ca.MX.sym("m", self.sparsity.nnz())
        M = ca.MX(self.sparsity, m)
        x0_k = x0[self.kept.tolist()]
        c = x0[self.elim.tolist()] + ca.mtimes(M, x0_k)
        if name in ("fg", "fg_polynomial"):   # the integrator's arguments, then one call
            arguments = ca.Function("J_arguments", [p, x0, m], [x0_k, ca.vertcat(p, c, m)])
            return adjoint_cost(F, self.w, self.eq.p.numel(), arguments)
        sol = F(x0=x0_k, p=ca.vertcat(p, c, m))
        J = ca.dot(self.w, sol["qf"])
        if name == "f":
            xf = ca.MX.zeros(self.eq.nx)
            xf[self.kept.tolist()] = sol["xf"]
            xf[self.elim.tolist()] = c - ca.mtimes(M, sol["xf"])
            return ca.Function("J", [p, x0, m], [J, sol["qf"], xf])
        # forward sensitivities over all of p, as the pilot's own graph (also tried: only
        # the a0 and l_op directions the gradient needs, 32 of 273: not faster on CasADi's
        # VM, 158 against 115 s at T = 0.5, probe of 2026-12-24 05:00 UTC, load 4)
        return ca.Function("J_grad_fwd", [p, x0, m], [J, ca.jacobian(J, p).T])


class BoundCost:
    """One pilot's J functions on the shared graph: ``graph[name](p)`` as on its own."""

    def __init__(self, shared, invariants, x0, own=None):
        self.shared, self.invariants, self.x0, self._own = shared, invariants, x0, own
        self.m = invariants.M[shared.rows, shared.cols]

    def holds(self, pvec) -> bool:
        """Whether the pilot's linear invariants hold at the parameter vector pvec."""
        return self.invariants.holds(self.shared.eq, pvec, self.x0)

    def __getitem__(self, name):
        if name == "fg_forward" and self._own is not None:
            return self._forward_on_own
        fn = self.shared[name]
        return lambda p: fn(p, self.x0, self.m)

    def _forward_on_own(self, p):
        """(J, dJ/dp) by forward sensitivities on the pilot's own graph (the last fallback
        when both backward solves fail): its parameters (kp, kv, alpha, a0, l_op) are 35
        directions, the shared model's 273, and on CasADi's VM that made it 2.5x faster
        (47 against 115 s at T = 0.5, probe of 2026-12-24 05:00 UTC, load 4). The same
        function as on the pilot's own model; the gradient is zero outside them."""
        graph = self._own()
        eq_s, eq_o = self.shared.eq, graph.eq
        p = np.asarray(p, float).ravel()
        p_own = np.array(eq_o.p_default, float).ravel()
        for k, sl in eq_o.param_slices.items():
            p_own[sl] = p[eq_s.param_slices[k]]
        J, g_own = graph["fg_forward"](p_own)
        g_own, g = np.array(g_own).ravel(), np.zeros(p.size)
        for k, sl in eq_o.param_slices.items():
            g[eq_s.param_slices[k]] = g_own[sl]
        return J, g
