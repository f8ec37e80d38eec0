"""Bond-graph elements, one family per module behind the protocol of `base.Element`:
sources, storages, the resistor, two-ports, junctions, signal blocks and the constraint."""
from pilotbdft.bondgraph.elements.base import Element, OnePort, SignalView
from pilotbdft.bondgraph.elements.constraint import Constraint
from pilotbdft.bondgraph.elements.junctions import Junction, One, Zero
from pilotbdft.bondgraph.elements.resistor import R
from pilotbdft.bondgraph.elements.signals import Function, Input, Integrator
from pilotbdft.bondgraph.elements.sources import MSe, MSf, Se, Sf
from pilotbdft.bondgraph.elements.storage import C, I, Storage
from pilotbdft.bondgraph.elements.twoports import GY, MGY, MTF, TF

__all__ = ["Element", "OnePort", "SignalView", "Constraint", "Junction", "One", "Zero", "R",
           "Function", "Input", "Integrator", "MSe", "MSf", "Se", "Sf", "C", "I", "Storage",
           "GY", "MGY", "MTF", "TF"]
