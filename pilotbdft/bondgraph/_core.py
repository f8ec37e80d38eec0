"""Ports, bonds, signal wiring and the error type of the engine.

A bond joins two power ports of equal size n (n = 1: scalar bond; n > 1: multibond).
Its half-arrow points from `tail` to `head`: positive power e.f flows that way.
Causality is stored on the bond as the port that *receives* the effort (the causal stroke).
"""
from __future__ import annotations

from dataclasses import dataclass, field


class BondGraphError(ValueError):
    """Any modelling error: bad connection, causality conflict, unknown parameter..."""


@dataclass(eq=False)
class Port:
    """A power port of an element: size n, at most one bond."""
    element: "object"
    name: str
    size: int
    bond: "Bond | None" = None

    @property
    def label(self) -> str:
        return f"{self.element.name}.{self.name}"

    @property
    def sign(self) -> int:
        """+1 when the bond points into this port (power in), -1 when it points out."""
        return 1 if self.bond.head is self else -1

    @property
    def effort_in(self) -> bool | None:
        """True when this port receives effort (stroke at this end); None if unassigned."""
        if self.bond is None or self.bond.effort_to is None:
            return None
        return self.bond.effort_to is self

    def other(self) -> "Port":
        return self.bond.head if self.bond.tail is self else self.bond.tail


@dataclass(eq=False)
class Bond:
    """A (multi)bond tail -> head; `effort_to` is the port that receives the effort."""
    tail: Port
    head: Port
    name: str
    effort_to: Port | None = None

    @property
    def size(self) -> int:
        return self.tail.size

    def set_effort_in(self, port: Port, value: bool) -> None:
        self.effort_to = port if value else (self.head if port is self.tail else self.tail)

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"Bond({self.name}: {self.tail.label} -> {self.head.label})"


@dataclass(eq=False)
class SignalLink:
    """A signal bond: carries output `src_output` of `src` into input `dst_input` of `dst`."""
    src: object
    src_output: str
    dst: object
    dst_input: str


@dataclass
class Param:
    """A symbolic model parameter with its default value and unit."""
    name: str
    symbol: object
    default: object
    unit: str = ""
    description: str = ""
    shape: tuple = field(default=(1, 1))
