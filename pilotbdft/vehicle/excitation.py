"""Excitation axes: the direction of the airframe acceleration that drives a BDFT sweep.

An axis is a named unit vector in airframe axes (x forward, y up, z right; the MoBL thorax
frame). The sweep drives a(t) = A sin(2 pi f t) along it. Axes are a registry: a new axis
is one `register_axis(Axis(...))` call, and every consumer (the compiled integrators, the
settings, the CLI's `--axis` choices, plot titles) takes it from here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pilotbdft._registry import Registry

__all__ = ["Axis", "register_axis", "get_axis", "axis_names"]


@dataclass(frozen=True)
class Axis:
    """A named excitation direction: `direction` in airframe axes (normalised on
    registration), and the words used in titles (`title`, e.g. "Lateral")."""
    name: str
    direction: tuple
    title: str

    def vector(self) -> np.ndarray:
        """The unit direction as a numpy array (airframe axes)."""
        return np.asarray(self.direction, float)


_AXES = Registry("excitation axis")


def register_axis(axis: Axis) -> Axis:
    """Add (or replace) an axis; its direction is normalised. Returns the stored axis."""
    d = np.asarray(axis.direction, float).ravel()
    if d.size != 3 or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ValueError(f"axis {axis.name!r}: direction must be a non-zero 3-vector, got {axis.direction}")
    return _AXES.register(axis.name, Axis(axis.name, tuple((d / np.linalg.norm(d)).tolist()), axis.title))


def get_axis(axis: str | Axis) -> Axis:
    """The registered axis of that name (an Axis passes through)."""
    return axis if isinstance(axis, Axis) else _AXES.get(axis)


def axis_names() -> list:
    """Names of the registered axes, in registration order."""
    return _AXES.names()


register_axis(Axis("lateral", (0.0, 0.0, 1.0), "Lateral"))          # airframe z (right)
register_axis(Axis("vertical", (0.0, 1.0, 0.0), "Vertical"))        # airframe y (up)
register_axis(Axis("longitudinal", (1.0, 0.0, 0.0), "Longitudinal"))  # airframe x (forward)
