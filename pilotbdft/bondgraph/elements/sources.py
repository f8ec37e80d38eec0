"""Sources: effort and flow, constant or modulated by signals and time."""
from __future__ import annotations

from pilotbdft.bondgraph._coerce import as_vector
from pilotbdft.bondgraph.elements.base import OnePort, evaluate

__all__ = ["Se", "Sf", "MSe", "MSf"]

class _Source(OnePort):
    """A one-port imposing its `value` (number/vector/expression, or callable(s))."""
    imposes_effort = True

    def __init__(self, name, value=0.0, size=1, signal_inputs=()):
        super().__init__(name, size, signal_inputs)
        self.value = value

    def fixed_causality(self):
        return [(self.p, not self.imposes_effort)]

    def _value(self, ev):
        return as_vector(evaluate(self.value, ev, self), self.size, f"{self.name} value")


class Se(_Source):
    """Effort source; `value` is a number/vector/expression or callable(s) for MSe."""
    kind = "Se"

    def effort_out(self, port, ev):
        return self._value(ev)


class Sf(_Source):
    """Flow source; the flow is along the bond's half-arrow."""
    kind = "Sf"
    imposes_effort = False

    def flow_out(self, port, ev):
        return self._value(ev)


class MSe(Se):
    """Modulated effort source: value = callable(s) of signal inputs and time."""
    kind = "MSe"


class MSf(Sf):
    """Modulated flow source: value = callable(s) of signal inputs and time."""
    kind = "MSf"
