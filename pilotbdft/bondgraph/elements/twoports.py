"""Two-ports: transformers (TF, MTF) and gyrators (GY, MGY), square or not."""
from __future__ import annotations

import casadi as ca

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph._coerce import as_matrix
from pilotbdft.bondgraph.elements.base import Element, evaluate

__all__ = ["TF", "MTF", "GY", "MGY"]

class _TwoPort(Element):
    """Ports p1 (size1) and p2 (size2) related by a ratio matrix of shape size2 x size1.

    `flips`: a transformer passes effort causality across (one port receives effort, the
    other gives it); a gyrator turns it (both ports alike)."""
    flips = True

    def __init__(self, name, ratio, size1=1, size2=None, signal_inputs=(), invertible=None):
        size2 = size1 if size2 is None else size2
        super().__init__(name, signal_inputs=signal_inputs, p1=size1, p2=size2)
        self.ratio = ratio
        self.invertible = self._default_invertible(size1, size2) if invertible is None else invertible
        if self.invertible and size1 != size2:
            raise BondGraphError(f"{name}: a non-square {self.kind} cannot be invertible")

    def _default_invertible(self, size1, size2):
        return False

    def _matrix(self, ev):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        return as_matrix(evaluate(self.ratio, ev, self), p2.size, p1.size, f"{self.name} ratio")

    def fixed_causality(self):
        if self.invertible:
            return []
        return [(self.ports["p1"], False), (self.ports["p2"], self.flips)]

    def propagate(self):
        p1, p2 = self.ports["p1"], self.ports["p2"]
        a, b = p1.effort_in, p2.effort_in
        if a is not None and b is None:
            return [(p2, a != self.flips)]
        if b is not None and a is None:
            return [(p1, b != self.flips)]
        if a is not None and (a == b) == self.flips:
            raise BondGraphError(self._conflict(a))
        return []


class TF(_TwoPort):
    """Transformer: f2 = T f1, e1 = T^T e2 (T of shape size2 x size1).
    `ratio` is a number/matrix/expression, or callable(s) for an MTF."""
    kind = "TF"

    def _default_invertible(self, size1, size2):
        return size1 == size2

    def _conflict(self, a):
        return (f"{self.name}: causal conflict, both ports "
                f"{'receive' if a else 'give'} effort")

    def T(self, ev):
        """The transformer matrix."""
        return self._matrix(ev)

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


class GY(_TwoPort):
    """Gyrator: e1 = X^T f2, e2 = X f1 (X of shape size2 x size1)."""
    kind = "GY"
    flips = False

    def _conflict(self, a):
        return (f"{self.name}: causal conflict, a gyrator's ports must both "
                "give or both receive effort")

    def X(self, ev):
        """The gyrator matrix."""
        return self._matrix(ev)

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
