"""Equation generation: from a causal bond graph to CasADi expressions
x' = f(t, x, u, p) and outputs y = g(t, x, u, p).

Every bond variable is computed on demand by the element that owns it causally
(memoised recursion). Two situations need more than substitution:

* An **algebraic loop** shows up as a variable needed while it is being computed. It is
  torn: a fresh symbol z stands for it, and z = expr(z) is kept as an implicit equation.
* A storage in **derivative causality** needs d/dt of its co-energy variable. This is written
  as J_x(expr) xdot with a symbolic xdot, which makes the state equations implicit but
  linear in xdot (the mass-matrix form M(x) xdot = b(x)).

Both sets of unknowns w = [xdot_dep; z] are then solved together. When the equations are
affine in w (always for linear junction structures and constant inertias) this is a
symbolic linear solve; otherwise a Newton rootfinder (implicit function) is used.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.causality import CausalityReport, assign_causality
from pilotbdft.bondgraph.elements import Input, Integrator, Storage


class Evaluator:
    """Computes bond efforts/flows and signals symbolically, memoised, tearing loops."""

    def __init__(self, model, t, x_of, xdot_of, u_of):
        self.model, self.t = model, t
        self._x_of, self._xdot_of, self._u_of = x_of, xdot_of, u_of
        self.memo: dict = {}
        self.stack: list = []
        self.tears: dict = {}          # key -> (symbol, expression or None)
        self.signal_src = {(s.dst, s.dst_input): s for s in model.signals}
        self.uses_xdot = False
        self.multipliers: dict = {}    # Constraint element -> lambda symbol

    # -- public accessors used by elements
    def x(self, el):
        return self._x_of[el]

    def u(self, el):
        return self._u_of[el]

    def e(self, port):
        return self._get(("e", port.bond), lambda: self._compute(port.bond, "e"))

    def f(self, port):
        return self._get(("f", port.bond), lambda: self._compute(port.bond, "f"))

    def signal_in(self, el, name):
        link = self.signal_src.get((el, name))
        if link is None:
            raise BondGraphError(f"{el.name}: signal input '{name}' is not connected")
        return self._get(("s", link.src, link.src_output),
                         lambda: link.src.signal_out(link.src_output, self))

    def multiplier(self, el):
        if el not in self.multipliers:
            self.multipliers[el] = ca.SX.sym(f"lambda_{el.name}", el.size)
        return self.multipliers[el]

    def ddt(self, expr, el):
        """Total time derivative of an expression of (t, x): J_x(expr) xdot + d/dt."""
        u_all = self._u_all
        if u_all.numel() and ca.depends_on(expr, u_all):
            raise BondGraphError(
                f"{el.name}: in derivative causality its input depends on an external input; "
                "model the input as an effort (e.g. a d'Alembert force) or soften the constraint")
        self.uses_xdot = True
        dexpr = ca.mtimes(ca.jacobian(expr, self._x_all), self._xdot_all)
        if ca.depends_on(expr, self.t):
            dexpr = dexpr + ca.jacobian(expr, self.t)
        return dexpr

    # -- internals
    def _get(self, key, compute):
        if key in self.memo:
            return self.memo[key]
        if key in self.stack:      # algebraic loop: tear this variable
            if key not in self.tears:
                size = key[1].size if key[0] in ("e", "f") else None
                if size is None:
                    raise BondGraphError("algebraic loop through signal "
                                         f"{key[1].name}.{key[2]}: break it with a state")
                sym = ca.SX.sym(f"z_{key[0]}_{key[1].name}", size)
                self.tears[key] = [sym, None, list(self.stack[self.stack.index(key):])]
            return self.tears[key][0]
        self.stack.append(key)
        try:
            value = compute()
        finally:
            self.stack.pop()
        if key in self.tears:
            self.tears[key][1] = value
            value = self.tears[key][0]
        self.memo[key] = value
        return value

    def _compute(self, bond, var):
        # effort is given by the element at the end that does NOT receive it
        receiver = bond.effort_to
        giver = bond.head if receiver is bond.tail else bond.tail
        try:
            if var == "e":
                return giver.element.effort_out(giver, self)
            return receiver.element.flow_out(receiver, self)
        except BondGraphError:
            raise
        except Exception as exc:  # a law raised: name the element
            el = giver.element if var == "e" else receiver.element
            raise BondGraphError(f"{el.name}: its law failed ({type(exc).__name__}: {exc})") from None


@dataclass
class ImplicitPart:
    """How the generator resolved algebraic loops and derivative causality.

    `method`: "explicit", "linear loop solved", "linear (mass-matrix form)" or "DAE
    (nonlinear implicit equations)"; `tears`: the torn (variable, bond) pairs and
    `tear_loops` the chain of variables each closes; `dependent`: indices of state
    derivatives solved with the mass matrix; `z`, `alg`: algebraic unknowns and residuals
    of a DAE; `mass_matrix`: the linear system's matrix when solved symbolically."""
    tears: list = field(default_factory=list)
    tear_loops: list = field(default_factory=list)
    dependent: list = field(default_factory=list)
    method: str = "explicit"
    z: object = None
    alg: object = None
    mass_matrix: object = None


@dataclass
class Equations:
    """Generated symbolic equations of a bond graph."""
    model: object
    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    state_names: list
    state_slices: dict
    input_names: list
    input_slices: dict
    param_names: list
    param_slices: dict
    p_default: np.ndarray
    x0: np.ndarray
    outputs: dict
    causality: CausalityReport
    implicit: "ImplicitPart" = None
    units: dict = field(default_factory=dict)
    z: ca.SX = None      # algebraic variables (only for nonlinear implicit loops)
    alg: ca.SX = None    # their residuals, alg(t, x, z, u, p) = 0

    @property
    def is_dae(self) -> bool:
        return self.z is not None and self.z.numel() > 0

    @property
    def nx(self) -> int:
        return int(self.x.numel())

    def function(self, name="ode"):
        if self.is_dae:
            raise BondGraphError("the model has nonlinear implicit equations; use dae_function()")
        return ca.Function(name, [self.t, self.x, self.u, self.p], [self.xdot],
                           ["t", "x", "u", "p"], ["xdot"])

    def dae_function(self, name="dae"):
        return ca.Function(name, [self.t, self.x, self.z, self.u, self.p],
                           [self.xdot, self.alg], ["t", "x", "z", "u", "p"], ["xdot", "alg"])

    def output_function(self, names=None, name="out"):
        names = list(self.outputs) if names is None else list(names)
        exprs = [ca.reshape(self.outputs[n], -1, 1) for n in names]
        y = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
        args, labels = [self.t, self.x, self.u, self.p], ["t", "x", "u", "p"]
        if self.is_dae:
            args, labels = args[:2] + [self.z] + args[2:], labels[:2] + ["z"] + labels[2:]
        return (ca.Function(name, args, [y], labels, ["y"]), names,
                [int(e.numel()) for e in exprs])

    def param_vector(self, values: dict | None = None) -> np.ndarray:
        """Default parameters with `values` (name -> number(s)) filled in, checked."""
        return _filled(self.p_default, values, self.param_slices, "parameter")

    def state_vector(self, values: dict | None = None) -> np.ndarray:
        """Initial states with `values` (name -> number(s)) filled in, checked."""
        return _filled(self.x0, values, self.state_slices, "initial state")


def _stack(items, size_of, prefix):
    names, slices, syms, i = [], {}, {}, 0
    for it in items:
        n = size_of(it)
        names.append(it.name)
        slices[it.name] = slice(i, i + n)
        i += n
    vec = ca.SX.sym(prefix, i)
    for it in items:
        syms[it] = vec[slices[it.name]]
    return names, slices, syms, vec


def generate(model, bond_outputs: bool = True) -> Equations:
    """Assign causality and generate x' = f(t, x, u, p) plus all outputs."""
    report = assign_causality(model)
    states = [el for el in model.elements.values()
              if (isinstance(el, Storage) and el.integral) or isinstance(el, Integrator)]
    inputs = [el for el in model.elements.values() if isinstance(el, Input)]
    t = ca.SX.sym("t")
    s_names, s_slices, x_of, x = _stack(states, lambda e: e.state_size, "x")
    _, _, xdot_of, xdot = _stack(states, lambda e: e.state_size, "xdot")
    i_names, i_slices, u_of, u = _stack(inputs, lambda e: e.size, "u")

    ev = Evaluator(model, t, x_of, xdot_of, u_of)
    ev._x_all, ev._xdot_all, ev._u_all = x, xdot, u
    rhs = ca.vertcat(*[el.derivative(ev) for el in states]) if states else ca.SX(0, 1)

    outputs = {}
    for el in states:
        outputs[f"{el.name}.{el.state_var}"] = x_of[el]
    if bond_outputs:
        for b in model.bonds:
            e, f = ev.e(b.head), ev.f(b.head)
            outputs[f"{b.name}.e"], outputs[f"{b.name}.f"] = e, f
            outputs[f"{b.name}.power"] = ca.dot(e, f)
    for el in model.elements.values():
        if isinstance(el, Storage):
            energy = el.energy(ev)
            if energy is not None:
                outputs[f"{el.name}.energy"] = energy
    for name, fn in model.outputs.items():
        outputs[name] = fn(ev)

    unresolved = [k for k, v in ev.tears.items() if v[1] is None]
    if unresolved:
        raise BondGraphError(f"algebraic loop could not be closed at {unresolved}")
    rhs, outputs, implicit = _solve_implicit(ev, rhs, outputs, x, xdot)

    # parameters: every free symbol must be a declared parameter
    params = list(model.params.values())
    p = ca.vertcat(*[prm.symbol for prm in params]) if params else ca.SX(0, 1)
    known = [t, x, u, p] + ([implicit.z] if implicit.z is not None else [])
    free = set(str(s) for s in ca.symvar(ca.vertcat(rhs, *[ca.reshape(v, -1, 1) for v in outputs.values()])))
    allowed = set(str(s) for k in known for s in ca.symvar(k)) if known else set()
    unknown = sorted(free - allowed)
    if unknown:
        raise BondGraphError(f"unknown parameter(s) {', '.join(unknown)}: declare them with "
                             "model.param(...) in the model that uses them")
    p_names, p_slices, i0 = [], {}, 0
    for prm in params:
        n = prm.symbol.numel()
        p_names.append(prm.name)
        p_slices[prm.name] = slice(i0, i0 + n)
        i0 += n
    p_default = np.concatenate([prm.default for prm in params]) if params else np.zeros(0)
    x0 = np.concatenate([el.init for el in states]) if states else np.zeros(0)
    if implicit.mass_matrix is not None:
        _check_regular(implicit, t, x, u, p, x0, p_default, s_names, s_slices)
    units = {prm.name: prm.unit for prm in params}
    return Equations(model, t, x, u, p, rhs, s_names, s_slices, i_names, i_slices,
                     p_names, p_slices, p_default, x0, outputs, report, implicit, units,
                     implicit.z, implicit.alg)


def _check_regular(info, t, x, u, p, x0, p_default, s_names, s_slices):
    """The linear equations J w = b for the torn loop variables and the derivative-
    causality rates must be solvable. A junction structure with redundant bonds (e.g. two
    junctions joined twice) or contradicting constraints gives a J that is singular for
    every state and parameter: symbolic solving would then silently produce inf/nan.
    J is checked structurally, then numerically at the initial point and at a perturbed
    point (a matrix singular at both is taken as singular everywhere)."""
    J = info.mass_matrix
    n = J.shape[0]
    if n == 0:
        return
    labels = []
    for i in info.dependent:
        name = next(nm for nm in s_names if s_slices[nm].start <= i < s_slices[nm].stop)
        k = i - s_slices[name].start
        labels.append(f"d/dt {name}" + (f"[{k}]" if s_slices[name].stop - s_slices[name].start > 1 else ""))
    for var, bond in info.tears:
        labels.append(f"{'effort' if var == 'e' else 'flow'} of bond {bond}")
    labels = labels[:n] + [f"unknown {i}" for i in range(len(labels), n)]

    def fail(null):
        idx = [i for i in range(n) if abs(null[i]) > 1e-8 * max(1.0, np.max(np.abs(null)))]
        which = ", ".join(labels[i] for i in (idx or range(n)))
        raise BondGraphError(
            "the junction structure is singular: the loop/constraint equations do not "
            f"determine {which}. Check for redundant bonds between junctions (two junctions "
            "joined by more than one bond), or constraints that contradict each other")

    if ca.sprank(J) < n:
        fail(np.ones(n))
    fn = ca.Function("J", [t, x, u, p], [J])
    rng = np.random.default_rng(12345)
    points = [(0.0, x0, np.zeros(u.numel()), p_default),
              (float(rng.uniform(0.1, 1.0)), x0 + rng.uniform(-0.5, 0.5, x0.size),
               rng.uniform(-0.5, 0.5, u.numel()), p_default * rng.uniform(0.9, 1.1, p_default.size))]
    null = None
    for tt, xx, uu, pp in points:
        Jn = np.array(fn(tt, xx, uu, pp), dtype=float)
        if not np.all(np.isfinite(Jn)):
            return  # cannot judge here; the simulation reports non-finite values
        sv_u, sv, sv_vt = np.linalg.svd(Jn)
        if sv[-1] > 1e-12 * max(sv[0], 1e-300):
            return
        null = sv_vt[-1]
    fail(null)


def _key_label(key) -> str:
    if key[0] in ("e", "f"):
        return f"{key[0]}({key[1].name})"
    return f"{key[1].name}.{key[2]}"


def _solve_implicit(ev, rhs, outputs, x, xdot):
    """Eliminate torn loop variables z and derivative-causality xdot from everything."""
    z_syms = [v[0] for v in ev.tears.values()]
    z_exprs = [v[1] for v in ev.tears.values()]
    # Lagrange multipliers: unknown lambda with residual r (written as lambda - (lambda - r))
    for el, lam in ev.multipliers.items():
        z_syms.append(lam)
        z_exprs.append(lam - el.residual(ev))
    info = ImplicitPart(tears=[(k[0], k[1].name) for k in ev.tears],
                        tear_loops=[[_key_label(k) for k in v[2]] for v in ev.tears.values()])
    if not z_syms and not ev.uses_xdot:
        return rhs, outputs, info
    z = ca.vertcat(*z_syms) if z_syms else ca.SX(0, 1)
    # explicit part: state derivatives that depend on no unknown are substituted first
    w_parts, w_res = [], []
    if ev.uses_xdot:
        dep = [i for i in range(rhs.numel())
               if ca.depends_on(rhs[i], ca.vertcat(xdot, z))]
        info.dependent = dep
        sub_xdot = ca.SX(xdot)
        explicit = [i for i in range(rhs.numel()) if i not in dep]
        sub_xdot = ca.substitute(xdot, ca.vertcat(*[xdot[i] for i in explicit]),
                                 ca.vertcat(*[rhs[i] for i in explicit])) if explicit else xdot
        rhs = ca.substitute(rhs, xdot, sub_xdot)
        z_exprs = [ca.substitute(ze, xdot, sub_xdot) for ze in z_exprs]
        outputs = {k: ca.substitute(v, xdot, sub_xdot) for k, v in outputs.items()}
        xd_dep = ca.vertcat(*[xdot[i] for i in dep]) if dep else ca.SX(0, 1)
        w_parts.append(xd_dep)
        w_res.append(xd_dep - ca.vertcat(*[rhs[i] for i in dep]) if dep else ca.SX(0, 1))
    if z_syms:
        w_parts.append(z)
        w_res.append(z - ca.vertcat(*z_exprs))
    w = ca.vertcat(*w_parts)
    res = ca.vertcat(*w_res)
    J = ca.jacobian(res, w)
    if ca.depends_on(J, w):
        # nonlinear implicit equations: keep w as algebraic variables of a DAE (IDAS)
        info.method, info.z, info.alg = "DAE (nonlinear implicit equations)", w, res
        return rhs, outputs, info
    b = -ca.substitute(res, w, ca.SX.zeros(w.shape))
    w_sol = ca.solve(J, b)
    info.method = "linear (mass-matrix form)" if ev.uses_xdot else "linear loop solved"
    info.mass_matrix = J
    rhs = ca.substitute(rhs, w, w_sol) if rhs.numel() else rhs
    outputs = {k: ca.substitute(v, w, w_sol) for k, v in outputs.items()}
    return rhs, outputs, info


def _filled(default: np.ndarray, values: dict | None, slices: dict, what: str) -> np.ndarray:
    """A copy of `default` with named slices replaced; unknown names, wrong sizes and
    non-finite numbers are refused with the name."""
    out = default.copy()
    for k, v in (values or {}).items():
        if k not in slices:
            raise BondGraphError(f"unknown {what.split()[-1]} '{k}' (known: {', '.join(slices)})")
        sl = slices[k]
        arr = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
        if arr.size != sl.stop - sl.start:
            raise BondGraphError(f"{what} '{k}' needs {sl.stop - sl.start} values, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise BondGraphError(f"{what} '{k}' must be finite")
        out[sl] = arr
    return out
