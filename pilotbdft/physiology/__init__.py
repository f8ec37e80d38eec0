"""Hill-type muscles, the reflex (CNS) law and muscle work, built from bond-graph parts."""
from .hill import VMAX, clip, f1, f2, f3, hill_force, reflex_activation
from .muscle import hill_muscle

__all__ = ["VMAX", "clip", "f1", "f2", "f3", "hill_force", "reflex_activation", "hill_muscle"]
