"""Signal blocks: external inputs, functions of signals, signal integrators."""
from __future__ import annotations

import numpy as np

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph._coerce import as_vector
from pilotbdft.bondgraph.elements.base import Element, SignalView

__all__ = ["Input", "Function", "Integrator"]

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
    state_var = "x"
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
