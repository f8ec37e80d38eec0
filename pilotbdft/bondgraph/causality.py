"""Sequential causality assignment (SCAP) with preferred integral causality.

Order: fixed causalities (sources, non-invertible transformers/gyrators, one-way
resistors) -> storages (integral preferred) -> indifferent resistors -> any bond still
open (junction structures: these make algebraic loops). Each choice is propagated through
junctions and two-ports before the next one. Storages that end up in derivative causality
are reported, with the causal path that imposes their input.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.elements import R


@dataclass
class CausalityReport:
    """What causality assignment had to decide: dependent storages and free choices."""
    derivative: list = field(default_factory=list)   # storage elements in derivative causality
    arbitrary: list = field(default_factory=list)     # bonds whose causality was chosen freely

    def describe(self) -> str:
        lines = []
        for el in self.derivative:
            lines.append(f"derivative causality: {el.kind} '{el.name}' (bond {el.p.bond.name}); "
                         "its input is fixed by other storages or sources, resolved in "
                         "mass-matrix form")
        for b in self.arbitrary:
            lines.append(f"arbitrary causality on bond {b.name} "
                         f"({b.tail.label} -> {b.head.label}): may form an algebraic loop")
        return "\n".join(lines) or "all storages in integral causality, no free choice"


def _propagate(model, queue):
    """Apply forced assignments until nothing changes; raise on conflicts."""
    while queue:
        port, value = queue.pop()
        current = port.effort_in
        if current is None:
            port.bond.set_effort_in(port, value)
            for p in (port.bond.tail, port.bond.head):
                try:
                    queue.extend(p.element.propagate())
                except BondGraphError as exc:
                    raise BondGraphError(f"{exc} [while propagating bond {port.bond.name}]") from None
        elif current != value:
            raise BondGraphError(
                f"causal conflict on bond {port.bond.name} ({port.bond.tail.label} -> "
                f"{port.bond.head.label}): {port.element.name} requires the "
                f"{'effort' if value else 'flow'} to come in at {port.label}")


def assign_causality(model) -> CausalityReport:
    """Assign a causal stroke to every bond (SCAP); raise BondGraphError on conflicts."""
    model.check()
    for b in model.bonds:
        b.effort_to = None
    report = CausalityReport()
    els = list(model.elements.values())
    for el in els:
        _propagate(model, list(el.fixed_causality()))
    for el in els:
        if el.storage and el.p.effort_in is None:
            _propagate(model, list(el.preferred_causality()))
    for el in els:
        if el.storage and not el.integral:
            report.derivative.append(el)
    for el in els:
        if isinstance(el, R) and el.p.effort_in is None:
            _propagate(model, [(el.p, False)])
    for b in model.bonds:
        if b.effort_to is None:
            report.arbitrary.append(b)
            _propagate(model, [(b.head, True)])
    for el in els:  # final consistency check of every rule
        el.propagate()
    return report
