"""Storages: C (springs, capacitors) and I (masses, inductors), linear or nonlinear,
in integral or derivative causality."""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph._coerce import as_matrix, as_vector
from pilotbdft.bondgraph.elements.base import OnePort, SignalView, evaluate

__all__ = ["Storage", "C", "I"]

class Storage(OnePort):
    """A one-port with a state: in integral causality when its port receives the input
    its law integrates (effort for I, flow for C)."""
    storage = True
    signal_outputs = ("x",)
    integrates_effort = False   # I integrates effort into momentum; C integrates flow

    def __init__(self, name, size, init, signal_inputs, linear, law, energy, keywords):
        if (linear is None) == (law is None):
            raise BondGraphError(f"{name}: give exactly one of {keywords[0]}= or {keywords[1]}=")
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
        """Whether the storage is in integral causality (its state is a state variable)."""
        return self.p.effort_in is self.integrates_effort

    def signal_out(self, name, ev):
        if name == "x":
            return ev.x(self) if self.integral else self._dependent_state(ev)
        return super().signal_out(name, ev)

    def _linear_matrix(self, ev):
        return as_matrix(evaluate(self.linear, ev, self), self.size, what=f"{self.name} parameter")

    def preferred_causality(self):
        return [(self.p, self.integrates_effort)]

    def _linear_only(self):
        """Derivative causality differentiates the inverse law: only linear laws have one here."""
        if self.law is not None:
            raise BondGraphError(f"{self.name}: a nonlinear {self.kind} in derivative causality is "
                                 "not supported; soften or reorder the model")


class C(Storage):
    """Capacitor/spring. Linear: e = K q (`stiffness`, number/vector/matrix/expression).
    Nonlinear: `effort=callable(q, s)` and optionally `energy=callable(q, s)`."""
    kind = "C"
    state_var = "q"

    def __init__(self, name, stiffness=None, size=1, init=None, effort=None, energy=None,
                 signal_inputs=()):
        super().__init__(name, size, init, signal_inputs, stiffness, effort, energy,
                         ("stiffness", "effort"))

    def effort_out(self, port, ev):  # integral causality
        q = ev.x(self)
        if self.law is not None:
            return as_vector(self.law(q, SignalView(self, ev)), self.size, f"{self.name} effort")
        return ca.mtimes(self._linear_matrix(ev), q)

    def flow_out(self, port, ev):  # derivative causality: f_in = d/dt (K^-1 e)
        self._linear_only()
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
    state_var = "p"
    integrates_effort = True

    def __init__(self, name, mass=None, size=1, init=None, flow=None, energy=None,
                 signal_inputs=()):
        super().__init__(name, size, init, signal_inputs, mass, flow, energy, ("mass", "flow"))

    def flow_out(self, port, ev):  # integral causality
        p = ev.x(self)
        if self.law is not None:
            f_in = as_vector(self.law(p, SignalView(self, ev)), self.size, f"{self.name} flow")
        else:
            f_in = ca.solve(self._linear_matrix(ev), p)
        return port.sign * f_in

    def effort_out(self, port, ev):  # derivative causality: e = d/dt (M f_in)
        self._linear_only()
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
