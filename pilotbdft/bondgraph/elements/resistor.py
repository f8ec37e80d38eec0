"""The resistor: linear (causality indifferent) or nonlinear in either direction."""
from __future__ import annotations

import casadi as ca

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph._coerce import as_matrix, as_vector
from pilotbdft.bondgraph.elements.base import OnePort, SignalView, evaluate

__all__ = ["R"]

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
        """A linear R (or one with both laws) accepts either causality."""
        return self.resistance is not None or (self.effort_law and self.flow_law)

    def fixed_causality(self):
        if self.indifferent:
            return []
        return [(self.p, self.effort_law is None)]

    def effort_out(self, port, ev):
        f_in = port.sign * ev.f(port)
        if self.effort_law is not None:
            return as_vector(self.effort_law(f_in, SignalView(self, ev)), self.size, self.name)
        return ca.mtimes(as_matrix(evaluate(self.resistance, ev, self), self.size), f_in)

    def flow_out(self, port, ev):
        e = ev.e(port)
        if self.flow_law is not None:
            f_in = as_vector(self.flow_law(e, SignalView(self, ev)), self.size, self.name)
        else:
            f_in = ca.solve(as_matrix(evaluate(self.resistance, ev, self), self.size), e)
        return port.sign * f_in
