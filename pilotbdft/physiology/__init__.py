"""Hill-type muscles, their force laws (a registry, `laws`), the reflex (CNS) law and
muscle work, built from bond-graph parts."""
from pilotbdft.physiology.hill import VMAX, clip, reflex_activation
from pilotbdft.physiology.laws import MuscleLaw, get_law, law_names, register_law
from pilotbdft.physiology.laws.chapter import f1, f2, f3
from pilotbdft.physiology.muscle import MuscleOptions, MuscleSpec, ReflexLaw, hill_muscle

__all__ = ["VMAX", "clip", "f1", "f2", "f3", "reflex_activation", "hill_muscle", "MuscleSpec", "ReflexLaw", "MuscleOptions", "MuscleLaw",
           "get_law", "law_names", "register_law"]
