"""Muscle force laws: a registry of `MuscleLaw`s, each in a module of its own.

A law gives the three curves of a Hill-type muscle in normalised form,

    F = f0 (f1(x) f2(v) a + f3(x)),   x = l / l_norm,   v = l' / vmax,

f1 the active force-length curve, f2 the force-velocity curve (v > 0 lengthening), f3 the
passive force-length curve; each accepts numbers, NumPy arrays or CasADi expressions. The
muscle component, the pilot assembly (option `muscle_law`), the CLI (`--muscle-law`) and
the curves figure take laws from here by name, so a new law is one new module that calls
`register_law`. The chapter's law, eqs. (38)-(40), is `chapter`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pilotbdft._registry import Registry

__all__ = ["MuscleLaw", "register_law", "get_law", "law_names"]


@dataclass(frozen=True)
class MuscleLaw:
    """The curves f1 (active force-length), f2 (force-velocity), f3 (passive force-length)
    of a Hill-type law, and where it comes from (`source`)."""
    name: str
    f1: Callable
    f2: Callable
    f3: Callable
    source: str

    def force(self, x, v, a, f0=1.0):
        """Total tension [N], positive pulling the attachment points together."""
        return f0 * (self.f1(x) * self.f2(v) * a + self.f3(x))


_LAWS = Registry("muscle law")


def register_law(law: MuscleLaw) -> MuscleLaw:
    """Add (or replace) a law under its name."""
    return _LAWS.register(law.name, law)


def get_law(law: str | MuscleLaw) -> MuscleLaw:
    """The registered law of that name (a MuscleLaw passes through)."""
    return law if isinstance(law, MuscleLaw) else _LAWS.get(law)


def law_names() -> list:
    """Names of the registered laws."""
    return _LAWS.names()


from pilotbdft.physiology.laws import chapter  # noqa: E402,F401  (registers the chapter's law)
