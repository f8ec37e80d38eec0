"""Graph operations on models."""
from __future__ import annotations

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.elements import C, Constraint, One, R, Zero


def _take_bond(model, bond):
    if isinstance(bond, str):
        matches = [b for b in model.bonds if b.name == bond]
        if not matches:
            raise BondGraphError(f"{model.name}: no bond named '{bond}'")
        bond = matches[0]
    if bond not in model.bonds:
        raise BondGraphError(f"{model.name}: bond {bond.name} is not in this model")
    model.bonds.remove(bond)
    bond.tail.bond = bond.head.bond = None
    return bond


def constrain(model, bond, stabilization=20.0, name=None):
    """Exact-constraint rewrite: replace a bond whose two ends both impose their flow (a
    causal conflict closing a kinematic loop) by a Lagrange-multiplier Constraint element.
    Returns the element; its `violation` is available as the output '<name>.violation'."""
    bond = _take_bond(model, bond)
    name = name or f"exact_{bond.name}"
    c = model.add(Constraint(name, bond.size, stabilization))
    model.bond(bond.tail, c.port("p1"), name=f"{name}.in")
    model.bond(c.port("p2"), bond.head, name=f"{name}.out")
    model.add_output(f"{name}.violation", lambda ev, c=c: c.violation(ev))
    return c


def soften(model, bond, stiffness, damping, name=None):
    """Singular-perturbation rewrite: replace a rigid connection (one bond, which makes the
    flows at its two ends equal) by a stiff spring C and damper R acting on the relative
    flow. Returns the new (C, R) elements. Stiffness/damping may be numbers, matrices or
    parameter symbols."""
    bond = _take_bond(model, bond)
    name = name or f"soft_{bond.name}"
    tail, head, n = bond.tail, bond.head, bond.size
    z = model.add(Zero(f"{name}.force", n))
    j = model.add(One(f"{name}.relative", n))
    c = model.add(C(f"{name}.C", stiffness, size=n))
    r = model.add(R(f"{name}.R", damping, size=n))
    model.bond(tail, z, name=f"{name}.in")
    model.bond(z, head, name=f"{name}.out")
    model.bond(z, j)
    model.bond(j, c)
    model.bond(j, r)
    return c, r
