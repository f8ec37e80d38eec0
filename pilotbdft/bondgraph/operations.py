"""Graph operations on models."""
from __future__ import annotations

from ._core import BondGraphError
from .elements import C, One, R, Zero


def soften(model, bond, stiffness, damping, name=None):
    """Singular-perturbation rewrite: replace a rigid connection (one bond, which makes the
    flows at its two ends equal) by a stiff spring C and damper R acting on the relative
    flow. Returns the new (C, R) elements. Stiffness/damping may be numbers, matrices or
    parameter symbols."""
    if isinstance(bond, str):
        matches = [b for b in model.bonds if b.name == bond]
        if not matches:
            raise BondGraphError(f"{model.name}: no bond named '{bond}'")
        bond = matches[0]
    if bond not in model.bonds:
        raise BondGraphError(f"{model.name}: bond {bond.name} is not in this model")
    name = name or f"soft_{bond.name}"
    tail, head, n = bond.tail, bond.head, bond.size
    model.bonds.remove(bond)
    tail.bond = head.bond = None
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
