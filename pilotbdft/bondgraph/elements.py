"""Bond-graph elements: sources, storages, resistors, transformers, gyrators, junctions,
and signal blocks.

Every element computes its causal outputs from its causal inputs through an evaluator
`ev` (see `equations.py`), so one element class serves any causality it allows. Laws are
given as numbers, matrices, CasADi expressions (parameters) or Python callables that
return CasADi expressions; callables receive `s`, a view on the element's signal inputs
(`s["name"]`) and time (`s.t`).

Sign convention for one-port elements: with `f_in = sign * f` (sign = +1 when the bond
points into the element) the element's law is written in the "power in" convention.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ._core import BondGraphError, Port

# --------------------------------------------------------------------------- helpers


def as_matrix(value, n: int, m: int | None = None, what: str = "value") -> ca.SX:
    """Number -> value*I, vector -> diag, matrix/SX -> itself; checked against (n, m)."""
    m = n if m is None else m
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        v = ca.SX(value) if not isinstance(value, ca.MX) else value
        if v.shape == (1, 1) and (n, m) != (1, 1):
            return v * ca.SX.eye(n) if n == m else v * ca.SX.ones(n, m)
        if v.shape == (n, 1) and n == m and n > 1:
            return ca.diag(v)
        if v.shape != (n, m):
            raise BondGraphError(f"{what}: expected shape {(n, m)}, got {v.shape}")
        return v
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return ca.SX(float(arr) * np.eye(n, m))
    if arr.ndim == 1 and arr.size == n and n == m:
        return ca.SX(np.diag(arr))
    arr = arr.reshape(n, m) if arr.size == n * m else arr
    if arr.shape != (n, m):
        raise BondGraphError(f"{what}: expected shape {(n, m)}, got {arr.shape}")
    return ca.SX(arr)


def as_vector(value, n: int, what: str = "value") -> ca.SX:
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        v = ca.SX(value) if not isinstance(value, ca.MX) else value
        if v.shape == (1, 1) and n > 1:
            return v * ca.SX.ones(n, 1)
        if v.numel() != n:
            raise BondGraphError(f"{what}: expected {n} values, got shape {v.shape}")
        return ca.reshape(v, n, 1)
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise BondGraphError(f"{what}: expected {n} values, got {arr.size}")
    return ca.SX(arr)


class SignalView:
    """What a law callable sees: s["input"] for signal inputs, s.t for time."""

    def __init__(self, element, ev):
        self._element, self._ev = element, ev

    @property
    def t(self):
        return self._ev.t

    def __getitem__(self, name):
        return self._ev.signal_in(self._element, name)


def _evaluate(spec, ev, element, *args):
    """Evaluate a law spec: callables get (*args, SignalView)."""
    if callable(spec):
        return spec(*args, SignalView(element, ev))
    return spec


# --------------------------------------------------------------------------- base


class Element:
    kind = "element"
    storage = False

    def __init__(self, name: str, signal_inputs=(), **ports):
        if not name or not isinstance(name, str):
            raise BondGraphError("every element needs a non-empty string name")
        self.name = name
        self.ports = {pname: Port(self, pname, int(size)) for pname, size in ports.items()}
        for pname, size in ports.items():
            if int(size) < 1:
                raise BondGraphError(f"{name}: port '{pname}' must have size >= 1")
        self.signal_inputs = tuple(signal_inputs)
        self.model = None

    # -- connection helpers
    def port(self, name: str | None = None) -> Port:
        if name is None:
            if len(self.ports) != 1:
                raise BondGraphError(f"{self.name}: has ports {list(self.ports)}; name one")
            return next(iter(self.ports.values()))
        try:
            return self.ports[name]
        except KeyError:
            raise BondGraphError(f"{self.name}: no port '{name}' (has {list(self.ports)})") from None

    # -- causality: return forced (port, effort_in) pairs given current assignment
    def fixed_causality(self):
        return []

    def propagate(self):
        return []

    def preferred_causality(self):
        return []

    # -- equations
    def effort_out(self, port, ev):
        raise BondGraphError(f"{self.name}: cannot give effort at port '{port.name}'")

    def flow_out(self, port, ev):
        raise BondGraphError(f"{self.name}: cannot give flow at port '{port.name}'")

    state_size = 0
    signal_outputs: tuple = ()

    def signal_out(self, name, ev):
        p = self.ports.get("p")
        if p is not None and name in ("e", "f"):
            return ev.e(p) if name == "e" else ev.f(p)
        raise BondGraphError(f"{self.name}: no signal output '{name}'")

    def outputs(self):
        """Names of signal outputs another element may read."""
        return tuple(self.signal_outputs) + (("e", "f") if "p" in self.ports else ())


class OnePort(Element):
    def __init__(self, name, size=1, signal_inputs=()):
        super().__init__(name, signal_inputs=signal_inputs, p=size)

    @property
    def size(self):
        return self.ports["p"].size

    @property
    def p(self) -> Port:
        return self.ports["p"]


# --------------------------------------------------------------------------- sources


class Se(OnePort):
    """Effort source; `value` is a number/vector/expression or callable(s) for MSe."""
    kind = "Se"

    def __init__(self, name, value=0.0, size=1, signal_inputs=()):
        super().__init__(name, size, signal_inputs)
        self.value = value

    def fixed_causality(self):
        return [(self.p, False)]

    def effort_out(self, port, ev):
        return as_vector(_evaluate(self.value, ev, self), self.size, f"{self.name} value")


class Sf(OnePort):
    """Flow source; the flow is along the bond's half-arrow."""
    kind = "Sf"

    def __init__(self, name, value=0.0, size=1, signal_inputs=()):
        super().__init__(name, size, signal_inputs)
        self.value = value

    def fixed_causality(self):
        return [(self.p, True)]

    def flow_out(self, port, ev):
        return as_vector(_evaluate(self.value, ev, self), self.size, f"{self.name} value")


class MSe(Se):
    """Modulated effort source: value = callable(s) of signal inputs and time."""
    kind = "MSe"


class MSf(Sf):
    """Modulated flow source: value = callable(s) of signal inputs and time."""
    kind = "MSf"


# --------------------------------------------------------------------------- storages


class Storage(OnePort):
    storage = True
    signal_outputs = ("x",)

    def __init__(self, name, size, init, signal_inputs, linear, law, energy):
        super().__init__(name, size, signal_inputs)
        self.init = np.asarray(init, dtype=float).ravel() if init is not None else np.zeros(size)
        if self.init.size == 1 and size > 1:
            self.init = np.full(size, float(self.init[0]))
        if self.init.size != size:
            raise BondGraphError(f"{name}: initial state needs {size} values")
        self.linear, self.law, self.energy_law = linear, law, energy

    @property
    def state_size(self):
        return self.size if self.integral else 0

    @property
    def integral(self) -> bool:
        return self.p.effort_in is (self.kind == "I")

    def signal_out(self, name, ev):
        if name == "x":
            return ev.x(self) if self.integral else self._dependent_state(ev)
        return super().signal_out(name, ev)

    def _linear_matrix(self, ev):
        return as_matrix(_evaluate(self.linear, ev, self), self.size, what=f"{self.name} parameter")


class C(Storage):
    """Capacitor/spring. Linear: e = K q (`stiffness`, number/vector/matrix/expression).
    Nonlinear: `effort=callable(q, s)` and optionally `energy=callable(q, s)`."""
    kind = "C"

    def __init__(self, name, stiffness=None, size=1, init=None, effort=None, energy=None,
                 signal_inputs=()):
        if (stiffness is None) == (effort is None):
            raise BondGraphError(f"{name}: give exactly one of stiffness= or effort=")
        super().__init__(name, size, init, signal_inputs, stiffness, effort, energy)

    def preferred_causality(self):
        return [(self.p, False)]

    def effort_out(self, port, ev):  # integral causality
        q = ev.x(self)
        if self.law is not None:
            return as_vector(self.law(q, SignalView(self, ev)), self.size, f"{self.name} effort")
        return ca.mtimes(self._linear_matrix(ev), q)

    def flow_out(self, port, ev):  # derivative causality: f_in = d/dt (K^-1 e)
        if self.law is not None:
            raise BondGraphError(f"{self.name}: a nonlinear C in derivative causality is not "
                                 "supported; soften or reorder the model")
        q = ca.solve(self._linear_matrix(ev), ev.e(port))
        return port.sign * ev.ddt(q, self)

    def derivative(self, ev):
        return self.p.sign * ev.f(self.p)

    def _dependent_state(self, ev):
        return ca.solve(self._linear_matrix(ev), ev.e(self.p))

    def energy(self, ev):
        q = self.signal_out("x", ev)
        if self.energy_law is not None:
            return self.energy_law(q, SignalView(self, ev))
        if self.law is None:
            return 0.5 * ca.dot(q, ca.mtimes(self._linear_matrix(ev), q))
        return None


class I(Storage):
    """Inertia. Linear: f = M^-1 p (`mass`, number/vector/matrix/expression).
    Nonlinear: `flow=callable(p, s)` and optionally `energy=callable(p, s)`."""
    kind = "I"

    def __init__(self, name, mass=None, size=1, init=None, flow=None, energy=None,
                 signal_inputs=()):
        if (mass is None) == (flow is None):
            raise BondGraphError(f"{name}: give exactly one of mass= or flow=")
        super().__init__(name, size, init, signal_inputs, mass, flow, energy)

    def preferred_causality(self):
        return [(self.p, True)]

    def flow_out(self, port, ev):  # integral causality
        p = ev.x(self)
        if self.law is not None:
            f_in = as_vector(self.law(p, SignalView(self, ev)), self.size, f"{self.name} flow")
        else:
            f_in = ca.solve(self._linear_matrix(ev), p)
        return port.sign * f_in

    def effort_out(self, port, ev):  # derivative causality: e = d/dt (M f_in)
        if self.law is not None:
            raise BondGraphError(f"{self.name}: a nonlinear I in derivative causality is not "
                                 "supported; soften or reorder the model")
        return ev.ddt(self._dependent_state(ev), self)

    def derivative(self, ev):
        return ev.e(self.p)

    def _dependent_state(self, ev):
        return ca.mtimes(self._linear_matrix(ev), self.p.sign * ev.f(self.p))

    def energy(self, ev):
        if self.energy_law is not None:
            return self.energy_law(self.signal_out("x", ev), SignalView(self, ev))
        if self.law is None:
            f_in = self.p.sign * ev.f(self.p)
            return 0.5 * ca.dot(f_in, ca.mtimes(self._linear_matrix(ev), f_in))
        return None


# --------------------------------------------------------------------------- resistor


class R(OnePort):
    """Resistor. Linear: e = R f_in (`resistance`), causality indifferent.
    Nonlinear: `effort=callable(f_in, s)` (needs flow in) and/or `flow=callable(e, s)`."""
    kind = "R"

    def __init__(self, name, resistance=None, size=1, effort=None, flow=None, signal_inputs=()):
        if resistance is None and effort is None and flow is None:
            raise BondGraphError(f"{name}: give resistance=, effort= or flow=")
        super().__init__(name, size, signal_inputs)
        self.resistance, self.effort_law, self.flow_law = resistance, effort, flow

    @property
    def indifferent(self):
        return self.resistance is not None or (self.effort_law and self.flow_law)

    def fixed_causality(self):
        if self.indifferent:
            return []
        return [(self.p, self.effort_law is None)]

    def effort_out(self, port, ev):
        f_in = port.sign * ev.f(port)
        if self.effort_law is not None:
            return as_vector(self.effort_law(f_in, SignalView(self, ev)), self.size, self.name)
        return ca.mtimes(as_matrix(_evaluate(self.resistance, ev, self), self.size), f_in)

    def flow_out(self, port, ev):
        e = ev.e(port)
        if self.flow_law is not None:
            f_in = as_vector(self.flow_law(e, SignalView(self, ev)), self.size, self.name)
        else:
            f_in = ca.solve(as_matrix(_evaluate(self.resistance, ev, self), self.size), e)
        return port.sign * f_in


# --------------------------------------------------------------------------- two-ports


class TF(Element):
    """Transformer: f2 = T f1, e1 = T^T e2 (T of shape size2 x size1).
    `ratio` is a number/matrix/expression, or callable(s) for an MTF."""
    kind = "TF"

    def __init__(self, name, ratio, size1=1, size2=None, signal_inputs=(), invertible=None):
        size2 = size1 if size2 is None else size2
        super().__init__(name, signal_inputs=signal_inputs, p1=size1, p2=size2)
        self.ratio = ratio
        self.invertible = (size1 == size2) if invertible is None else invertible
        if self.invertible and size1 != size2:
            raise BondGraphError(f"{name}: a non-square transformer cannot be invertible")

    def T(self, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        return as_matrix(_evaluate(self.ratio, ev, self), p2.size, p1.size, f"{self.name} ratio")

    def fixed_causality(self):
        if self.invertible:
            return []
        return [(self.ports["p1"], False), (self.ports["p2"], True)]

    def propagate(self):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        a, b = p1.effort_in, p2.effort_in
        if a is not None and b is None:
            return [(p2, not a)]
        if b is not None and a is None:
            return [(p1, not b)]
        if a is not None and a == b:
            raise BondGraphError(f"{self.name}: causal conflict, both ports "
                                 f"{'receive' if a else 'give'} effort")
        return []

    def effort_out(self, port, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        T = self.T(ev)
        if port is p1:
            return ca.mtimes(T.T, ev.e(p2))
        return ca.solve(T.T, ev.e(p1))

    def flow_out(self, port, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        T = self.T(ev)
        if port is p2:
            return ca.mtimes(T, ev.f(p1))
        return ca.solve(T, ev.f(p2))


class MTF(TF):
    """Modulated transformer: ratio = callable(s), e.g. a rotation matrix from a signal."""
    kind = "MTF"


class GY(Element):
    """Gyrator: e1 = X^T f2, e2 = X f1 (X of shape size2 x size1)."""
    kind = "GY"

    def __init__(self, name, ratio, size1=1, size2=None, signal_inputs=(), invertible=None):
        size2 = size1 if size2 is None else size2
        super().__init__(name, signal_inputs=signal_inputs, p1=size1, p2=size2)
        self.ratio = ratio
        self.invertible = False if invertible is None else invertible

    def X(self, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        return as_matrix(_evaluate(self.ratio, ev, self), p2.size, p1.size, f"{self.name} ratio")

    def fixed_causality(self):
        if self.invertible:
            return []
        return [(self.ports["p1"], False), (self.ports["p2"], False)]

    def propagate(self):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        a, b = p1.effort_in, p2.effort_in
        if a is not None and b is None:
            return [(p2, a)]
        if b is not None and a is None:
            return [(p1, b)]
        if a is not None and a != b:
            raise BondGraphError(f"{self.name}: causal conflict, a gyrator's ports must both "
                                 "give or both receive effort")
        return []

    def effort_out(self, port, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        X = self.X(ev)
        return ca.mtimes(X.T, ev.f(p2)) if port is p1 else ca.mtimes(X, ev.f(p1))

    def flow_out(self, port, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        X = self.X(ev)
        return ca.solve(X, ev.e(p2)) if port is p1 else ca.solve(X.T, ev.e(p1))


class MGY(GY):
    """Modulated gyrator: ratio = callable(s), e.g. [h]x in the Euler junction structure."""
    kind = "MGY"


# --------------------------------------------------------------------------- junctions


class Junction(Element):
    """0- or 1-junction of a given bond size; ports are created as bonds attach."""

    def __init__(self, name, size=1):
        super().__init__(name)
        self.size = int(size)
        if self.size < 1:
            raise BondGraphError(f"{name}: size must be >= 1")

    def new_port(self) -> Port:
        name = f"p{len(self.ports) + 1}"
        self.ports[name] = Port(self, name, self.size)
        return self.ports[name]

    def port(self, name=None):
        return self.new_port() if name is None else super().port(name)

    # The "strong" port: the one that receives effort (0) / gives effort i.e. receives flow (1).
    def _is_strong(self, port):
        v = port.effort_in
        return None if v is None else (v if self.kind == "0" else not v)

    def propagate(self):
        ports = [p for p in self.ports.values() if p.bond is not None]
        state = [self._is_strong(p) for p in ports]
        n_strong = sum(1 for s in state if s is True)
        open_ = [p for p, s in zip(ports, state) if s is None]
        what = "effort" if self.kind == "0" else "flow"
        if n_strong > 1:
            names = [p.other().element.name for p, s in zip(ports, state) if s]
            raise BondGraphError(f"{self.name}: causal conflict, {what} imposed by more than "
                                 f"one bond (from {', '.join(names)})")
        strong_value = self.kind == "0"  # effort_in value of the strong port
        if n_strong == 1:
            return [(p, not strong_value) for p in open_]
        if len(open_) == 1:
            return [(open_[0], strong_value)]
        if not open_ and ports:
            names = [p.other().element.name for p in ports]
            raise BondGraphError(f"{self.name}: causal conflict, no bond determines its "
                                 f"{what} (neighbours {', '.join(names)})")
        return []

    def _strong(self):
        for p in self.ports.values():
            if self._is_strong(p):
                return p
        raise BondGraphError(f"{self.name}: causality not assigned")

    def _sum_others(self, port, ev, var):
        total = ca.SX.zeros(self.size, 1)
        for p in self.ports.values():
            if p is not port and p.bond is not None:
                total = total + p.sign * var(p)
        return -port.sign * total


class Zero(Junction):
    """0-junction: common effort, flows sum to zero (inward positive)."""
    kind = "0"

    def effort_out(self, port, ev):
        return ev.e(self._strong())

    def flow_out(self, port, ev):
        return self._sum_others(port, ev, ev.f)


class One(Junction):
    """1-junction: common flow, efforts sum to zero (inward positive)."""
    kind = "1"

    def flow_out(self, port, ev):
        return ev.f(self._strong())

    def effort_out(self, port, ev):
        return self._sum_others(port, ev, ev.e)


# --------------------------------------------------------------------------- signal blocks


class Input(Element):
    """An external input signal u (size n), given at simulation time."""
    kind = "Input"
    signal_outputs = ("u",)

    def __init__(self, name, size=1, unit=""):
        super().__init__(name)
        self.size, self.unit = int(size), unit

    def signal_out(self, name, ev):
        if name != "u":
            raise BondGraphError(f"{self.name}: only output is 'u'")
        return ev.u(self)


class Function(Element):
    """A signal block: out = fn(s), e.g. a gain, a clip, a rotation matrix."""
    kind = "Fn"
    signal_outputs = ("y",)

    def __init__(self, name, fn, signal_inputs=()):
        super().__init__(name, signal_inputs=signal_inputs)
        self.fn = fn

    def signal_out(self, name, ev):
        return self.fn(SignalView(self, ev))


class Integrator(Element):
    """A signal state: dx/dt = rate(x, s). Used e.g. for attitude (quaternion) kinematics."""
    kind = "Int"
    signal_outputs = ("x",)

    def __init__(self, name, size, rate, init=None, signal_inputs=(), output=None):
        super().__init__(name, signal_inputs=signal_inputs)
        self.size, self.rate, self._output = int(size), rate, output
        self.init = np.zeros(self.size) if init is None else np.asarray(init, float).ravel()
        if self.init.size != self.size:
            raise BondGraphError(f"{name}: initial state needs {self.size} values")

    @property
    def state_size(self):
        return self.size

    def derivative(self, ev):
        return as_vector(self.rate(ev.x(self), SignalView(self, ev)), self.size, self.name)

    def signal_out(self, name, ev):
        x = ev.x(self)
        return self._output(x) if self._output is not None else x


# --------------------------------------------------------------------------- constraints


class Constraint(Element):
    """Exact constraint f1 = f2 between two flow-imposing sides that a bond could not join
    without a causal conflict (a closed kinematic loop). Both ports give the same unknown
    effort lambda (a Lagrange multiplier); the constraint enters at acceleration level,
    d/dt (f1 - f2) + beta (f1 - f2) = 0 (index reduction with velocity stabilisation),
    and is solved with the mass-matrix system. Power in minus power out is lambda.(f1 - f2),
    zero on the constraint."""
    kind = "λ"

    def __init__(self, name, size=1, stabilization=20.0):
        super().__init__(name, p1=size, p2=size)
        self.size, self.beta = int(size), float(stabilization)

    def fixed_causality(self):
        return [(self.ports["p1"], False), (self.ports["p2"], False)]

    def effort_out(self, port, ev):
        return ev.multiplier(self)

    def violation(self, ev):
        return ev.f(self.ports["p1"]) - ev.f(self.ports["p2"])

    def residual(self, ev):
        d = self.violation(ev)
        return ev.ddt(d, self) + self.beta * d
