"""0- and 1-junctions of any bond size; ports are created as bonds attach."""
from __future__ import annotations

import casadi as ca

from pilotbdft.bondgraph._core import BondGraphError, Port
from pilotbdft.bondgraph.elements.base import Element

__all__ = ["Junction", "Zero", "One"]

class Junction(Element):
    """0- or 1-junction of a given bond size; ports are created as bonds attach."""
    common_effort = True   # 0: one effort, flows sum to zero; 1: one flow, efforts sum

    def __init__(self, name, size=1):
        super().__init__(name)
        self.size = int(size)
        if self.size < 1:
            raise BondGraphError(f"{name}: size must be >= 1")

    def new_port(self) -> Port:
        """A fresh port for the next bond."""
        name = f"p{len(self.ports) + 1}"
        self.ports[name] = Port(self, name, self.size)
        return self.ports[name]

    def port(self, name=None):
        return self.new_port() if name is None else super().port(name)

    # The "strong" port: the one that receives effort (0) / gives effort i.e. receives flow (1).
    def _is_strong(self, port):
        v = port.effort_in
        return None if v is None else (v if self.common_effort else not v)

    def propagate(self):
        ports = [p for p in self.ports.values() if p.bond is not None]
        state = [self._is_strong(p) for p in ports]
        n_strong = sum(1 for s in state if s is True)
        open_ = [p for p, s in zip(ports, state) if s is None]
        what = "effort" if self.common_effort else "flow"
        if n_strong > 1:
            names = [p.other().element.name for p, s in zip(ports, state) if s]
            raise BondGraphError(f"{self.name}: causal conflict, {what} imposed by more than "
                                 f"one bond (from {', '.join(names)})")
        strong_value = self.common_effort  # effort_in value of the strong port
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
    common_effort = False

    def flow_out(self, port, ev):
        return ev.f(self._strong())

    def effort_out(self, port, ev):
        return self._sum_others(port, ev, ev.e)
