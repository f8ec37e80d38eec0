"""The element protocol: ports, causality hooks, causal outputs, states, energy.

Every element computes its causal outputs from its causal inputs through an evaluator
`ev` (see `equations.py`), so one element class serves any causality it allows. Laws are
given as numbers, matrices, CasADi expressions (parameters) or Python callables that
return CasADi expressions; callables receive `s`, a view on the element's signal inputs
(`s["name"]`) and time (`s.t`).

Sign convention for one-port elements: with `f_in = sign * f` (sign = +1 when the bond
points into the element) the element's law is written in the "power in" convention.
"""
from __future__ import annotations

from pilotbdft.bondgraph._core import BondGraphError, Port

__all__ = ["Element", "OnePort", "SignalView", "evaluate"]

class SignalView:
    """What a law callable sees: s["input"] for signal inputs, s.t for time."""

    def __init__(self, element, ev):
        self._element, self._ev = element, ev

    @property
    def t(self):
        return self._ev.t

    def __getitem__(self, name):
        return self._ev.signal_in(self._element, name)


def evaluate(spec, ev, element, *args):
    """Evaluate a law spec: callables get (*args, SignalView)."""
    if callable(spec):
        return spec(*args, SignalView(element, ev))
    return spec


class Element:
    """Base of every element. The protocol the equation generator relies on:

    - causality: `fixed_causality`, `propagate`, `preferred_causality` return
      (port, effort_in) pairs;
    - causal outputs: `effort_out(port, ev)`, `flow_out(port, ev)`, `signal_out(name, ev)`;
    - states: `state_size` (0 for none), `state_var` (its letter: q, p or x) and
      `derivative(ev)`; `energy(ev)` (None when unknown); `residual(ev)` for constraints.
    `kind` is only a display label: nothing dispatches on it.
    """
    kind = "element"
    storage = False
    state_var: str | None = None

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

    def derivative(self, ev):
        """Time derivative of the element's state (elements with state_size > 0)."""
        raise BondGraphError(f"{self.name}: has no state")

    def energy(self, ev):
        """Stored energy, or None when the element stores none or its law gives none."""
        return None

    def residual(self, ev):
        """Residual of an algebraic constraint the element imposes (constraints only)."""
        raise BondGraphError(f"{self.name}: imposes no constraint")

    def signal_out(self, name, ev):
        p = self.ports.get("p")
        if p is not None and name in ("e", "f"):
            return ev.e(p) if name == "e" else ev.f(p)
        raise BondGraphError(f"{self.name}: no signal output '{name}'")

    def outputs(self):
        """Names of signal outputs another element may read."""
        return tuple(self.signal_outputs) + (("e", "f") if "p" in self.ports else ())


class OnePort(Element):
    """An element with one port `p`."""

    def __init__(self, name, size=1, signal_inputs=()):
        super().__init__(name, signal_inputs=signal_inputs, p=size)

    @property
    def size(self):
        return self.ports["p"].size

    @property
    def p(self) -> Port:
        return self.ports["p"]
