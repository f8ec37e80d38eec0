"""The model container: elements, bonds, signal links, parameters, and composition.

A sub-model is an ordinary `Model` that exposes some inner ports under public names.
Adding it to a parent prefixes every inner name with the sub-model's name, so a rigid
body, a joint or a muscle is written once (as a factory function) and instantiated
many times.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import Bond, BondGraphError, Param, Port, SignalLink
from pilotbdft.bondgraph.elements import Element, Junction


class Model:
    """A bond graph: elements, bonds, signal links, parameters, exposed ports, outputs."""

    def __init__(self, name: str = "model"):
        self.name = name
        self.elements: dict[str, Element] = {}
        self.bonds: list[Bond] = []
        self.signals: list[SignalLink] = []
        self.params: dict[str, Param] = {}
        self.exposed: dict[str, object] = {}
        self.outputs: dict[str, object] = {}   # named extra outputs: callables(ev) -> expr
        self.meta: dict = {}

    # ------------------------------------------------------------------ building
    def add(self, *items):
        """Add elements or sub-models; returns the (last) item for chaining."""
        for item in items:
            if isinstance(item, Model):
                self._absorb(item)
            elif isinstance(item, Element):
                if item.name in self.elements:
                    raise BondGraphError(f"{self.name}: duplicate element name '{item.name}'")
                if item.model is not None and item.model is not self:
                    raise BondGraphError(f"{item.name}: element already belongs to model "
                                         f"'{item.model.name}'")
                item.model = self
                self.elements[item.name] = item
            else:
                raise BondGraphError(f"{self.name}: cannot add {type(item).__name__}")
        return items[-1] if items else None

    def param(self, name: str, default, unit: str = "", description: str = ""):
        """Declare a symbolic parameter and return its CasADi symbol."""
        if name in self.params:
            raise BondGraphError(f"{self.name}: duplicate parameter '{name}'")
        arr = np.atleast_1d(np.asarray(default, dtype=float))
        if not np.all(np.isfinite(arr)):
            raise BondGraphError(f"parameter '{name}': default must be finite, got {default}")
        shape = (arr.size, 1)
        sym = ca.SX.sym(name, *shape)
        self.params[name] = Param(name, sym, arr, unit, description, shape)
        return sym

    def nominal(self, value) -> np.ndarray | float:
        """The number an expression of this model's parameters takes at their defaults
        (numbers pass through unchanged): initial states and checks need numbers even
        where a law is symbolic in a parameter."""
        if not isinstance(value, (ca.SX, ca.MX, ca.DM)):
            return value
        syms = [prm.symbol for prm in self.params.values()]
        vals = [ca.DM(prm.default) for prm in self.params.values()]
        expr = ca.substitute([ca.SX(value)], syms, vals)[0] if syms else ca.SX(value)
        if not expr.is_constant():
            raise BondGraphError(f"{self.name}: expression depends on undeclared symbols")
        out = np.array(ca.evalf(expr), dtype=float)
        if out.size == 1:
            return float(out[0, 0])
        return out.ravel() if out.shape[1] == 1 else out

    def _resolve(self, end, what="bond end") -> Port:
        if isinstance(end, Port):
            return end
        if isinstance(end, Junction):
            return end.new_port()
        if isinstance(end, Element):
            return end.port()
        if isinstance(end, tuple) and len(end) == 2 and isinstance(end[0], Element):
            return end[0].port(end[1])
        if isinstance(end, str):
            return self.port(end)
        raise BondGraphError(f"{self.name}: cannot use {end!r} as a {what}")

    def bond(self, tail, head, name: str | None = None) -> Bond:
        """Connect two power ports; positive power flows tail -> head."""
        used = {bd.name for bd in self.bonds}
        if name is not None and name in used:
            raise BondGraphError(f"{self.name}: duplicate bond name '{name}'")
        created = []   # junction ports made for this bond: removed again if it fails
        try:
            t = self._resolve(tail)
            if isinstance(tail, Junction):
                created.append(t)
            h = self._resolve(head)
            if isinstance(head, Junction):
                created.append(h)
            for p in (t, h):
                if p.bond is not None:
                    raise BondGraphError(f"port {p.label} is already bonded ({p.bond.name})")
            if t is h:
                raise BondGraphError(f"bond {t.label} -> {h.label}: a port cannot be bonded "
                                     "to itself")
            if t.size != h.size:
                raise BondGraphError(f"bond {t.label} -> {h.label}: sizes differ "
                                     f"({t.size} vs {h.size})")
            for p in (t, h):
                if p.element.model is None:
                    self.add(p.element)
        except BondGraphError:
            for p in created:
                p.element.ports.pop(p.name, None)
            raise
        if name is None:   # auto names must not collide with given (or re-numbered) ones
            n = len(self.bonds) + 1
            while f"b{n}" in used:
                n += 1
            name = f"b{n}"
        b = Bond(t, h, name)
        t.bond = h.bond = b
        self.bonds.append(b)
        return b

    def connect_signal(self, src: Element, output: str, dst: Element, input_: str):
        """A signal bond: output `output` of `src` feeds input `input_` of `dst`."""
        for e in (src, dst):
            if e.model is None:
                self.add(e)
        if output not in src.outputs():
            raise BondGraphError(f"{src.name}: no signal output '{output}' "
                                 f"(has {list(src.outputs())})")
        if input_ not in dst.signal_inputs:
            raise BondGraphError(f"{dst.name}: no signal input '{input_}' "
                                 f"(declares {list(dst.signal_inputs)})")
        if any(s.dst is dst and s.dst_input == input_ for s in self.signals):
            raise BondGraphError(f"{dst.name}: signal input '{input_}' is already connected")
        self.signals.append(SignalLink(src, output, dst, input_))

    def expose(self, name: str, target):
        """Make an inner port (or signal source (element, output)) public under `name`."""
        self.exposed[name] = target
        return target

    def port(self, name: str):
        try:
            target = self.exposed[name]
        except KeyError:
            raise BondGraphError(f"{self.name}: no exposed port '{name}' "
                                 f"(has {list(self.exposed)})") from None
        return self._resolve(target)

    def add_output(self, name: str, fn):
        """A named output computed from the evaluator: fn(ev) -> CasADi expression."""
        self.outputs[name] = fn

    # ------------------------------------------------------------------ composition
    def _absorb(self, sub: "Model"):
        prefix = sub.name
        for el in sub.elements.values():
            el.name = f"{prefix}.{el.name}"
            el.model = None
            self.add(el)
        used = {bd.name for bd in self.bonds}
        for b in sub.bonds:
            b.name = f"{prefix}.{b.name}"
            if b.name in used:
                raise BondGraphError(f"{self.name}: duplicate bond name '{b.name}'")
        self.bonds.extend(sub.bonds)
        self.signals.extend(sub.signals)
        for pname, prm in sub.params.items():
            full = f"{prefix}.{pname}"
            if full in self.params:
                raise BondGraphError(f"{self.name}: duplicate parameter '{full}'")
            prm.name = full
            self.params[full] = prm
        for oname, fn in sub.outputs.items():
            self.outputs[f"{prefix}.{oname}"] = fn
        for ename, target in sub.exposed.items():
            self.exposed[f"{prefix}.{ename}"] = target
        self.meta.setdefault("submodels", []).append(prefix)

    # ------------------------------------------------------------------ queries
    def element(self, name: str) -> Element:
        try:
            return self.elements[name]
        except KeyError:
            raise BondGraphError(f"{self.name}: no element '{name}'") from None

    def check(self):
        """Structural checks before causality: unconnected ports, dangling signals."""
        for el in self.elements.values():
            for p in el.ports.values():
                if p.bond is None:
                    raise BondGraphError(f"{el.name}: port '{p.name}' is not connected")
            for inp in el.signal_inputs:
                if not any(s.dst is el and s.dst_input == inp for s in self.signals):
                    raise BondGraphError(f"{el.name}: signal input '{inp}' is not connected")
            if isinstance(el, Junction) and len([p for p in el.ports.values()]) < 2:
                raise BondGraphError(f"{el.name}: a junction needs at least two bonds")

    def __repr__(self):
        return (f"Model({self.name!r}: {len(self.elements)} elements, {len(self.bonds)} bonds, "
                f"{len(self.params)} parameters)")
