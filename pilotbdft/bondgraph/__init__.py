"""General multibond-graph engine: elements, junctions, vector bonds, causality,
generated CasADi state equations, power on every bond. Knows nothing about arms."""
from pilotbdft.bondgraph._core import Bond, BondGraphError, Param, Port, SignalLink
from pilotbdft.bondgraph.causality import CausalityReport, assign_causality
from pilotbdft.bondgraph.draw import listing, render, to_dot
from pilotbdft.bondgraph.elements import (C, GY, I, MGY, MSe, MSf, MTF, R, TF, Constraint,
                                          Function, Input, Integrator, One, Se, Sf, Zero)
from pilotbdft.bondgraph.equations import Equations, ImplicitPart, generate
from pilotbdft.bondgraph.model import Model
from pilotbdft.bondgraph.invariant_leaf import InvariantLeaf, invariant_leaf
from pilotbdft.bondgraph.reduction import (LinearInvariants, ReducedEquations, linear_invariants,
                                           reduce_states)
from pilotbdft.bondgraph.simulate import build_integrator, simulate

__all__ = ["Constraint", "Bond", "BondGraphError", "Param", "Port", "SignalLink", "CausalityReport",
           "assign_causality", "ImplicitPart", "C", "GY", "I", "MGY", "MSe", "MSf", "MTF", "R", "TF",
           "Function", "Input", "Integrator", "One", "Se", "Sf", "Zero", "Equations",
           "generate", "Model", "build_integrator", "simulate", "listing", "to_dot",
           "render", "LinearInvariants", "ReducedEquations", "linear_invariants", "reduce_states",
           "InvariantLeaf", "invariant_leaf"]
