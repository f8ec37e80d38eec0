"""Bond-graph elements, one family per module behind the protocol of `base.Element`:
sources, storages, the resistor, two-ports, junctions, signal blocks and the constraint."""
from .base import Element, OnePort, SignalView
from .constraint import Constraint
from .junctions import Junction, One, Zero
from .resistor import R
from .signals import Function, Input, Integrator
from .sources import MSe, MSf, Se, Sf
from .storage import C, I, Storage
from .twoports import GY, MGY, MTF, TF

__all__ = ["Element", "OnePort", "SignalView", "Constraint", "Junction", "One", "Zero", "R",
           "Function", "Input", "Integrator", "MSe", "MSf", "Se", "Sf", "C", "I", "Storage",
           "GY", "MGY", "MTF", "TF"]
