"""The exact constraint element (Lagrange multiplier) for closed kinematic loops."""
from __future__ import annotations

from pilotbdft.bondgraph.elements.base import Element

__all__ = ["Constraint"]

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
        """f1 - f2, zero on the constraint."""
        return ev.f(self.ports["p1"]) - ev.f(self.ports["p2"])

    def residual(self, ev):
        d = self.violation(ev)
        return ev.ddt(d, self) + self.beta * d
