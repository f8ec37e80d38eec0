"""Joints between bodies (or a body and the ground), from engine elements.

Spherical joint: the two joint points share their velocity (rigid, or softened by a stiff
C + R: singular perturbation), and a rotational spring-damper acts on the relative
rotation, expressed in the parent body's frame:

    w_rel = R_p^T (w_child - w_parent)      (0-junction, then an MTF)
    q_dev' = (0, w_rel) (x) q_dev / 2       (MTF 3 -> 4 into a C whose state is q_dev)
    V = 2 v^T K v, v = vector part of q_dev (= theta^T K theta / 2 for small rotations)

q_dev is the rotation from the rest orientation, so V is a true potential on SO(3): the
spring is conservative whatever the rotation's size.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from pilotbdft.bondgraph import MTF, C, Model, One, R, Zero
from pilotbdft.bondgraph._coerce import as_matrix
from pilotbdft.bondgraph.operations import soften
from pilotbdft.mechanics.rotations import quat_rate_matrix_left


def rotational_spring(model: Model, name, parent, child, stiffness, damping, init=(1, 0, 0, 0)):
    """Spring-damper on the relative rotation of child w.r.t. parent (parent-frame axes)."""
    K = as_matrix(stiffness, 3, what=f"{name} stiffness")
    zr = model.add(Zero(f"{name}.w_rel0", 3))
    model.bond(child.angular(), zr)
    model.bond(zr, parent.angular())
    jrel = model.add(One(f"{name}.w_rel", 3))
    if hasattr(parent, "att"):  # a moving parent: express w_rel in its frame
        to_parent = model.add(MTF(f"{name}.to_parent", lambda s: s["R"].T, 3, 3,
                                  signal_inputs=("R",)))
        parent.rotation_signal(to_parent)
        model.bond(zr, to_parent.port("p1"))
        model.bond(to_parent.port("p2"), jrel)
    else:  # ground or hinged parent whose frame is the reference frame at rest
        model.bond(zr, jrel)
    model.bond(jrel, model.add(R(f"{name}.damper", as_matrix(damping, 3, what=f"{name} damping"), size=3)))
    spring = model.add(C(f"{name}.spring", size=4, init=init,
                         effort=lambda q, s: ca.vertcat(0, 4 * ca.mtimes(K, q[1:4])),
                         energy=lambda q, s: 2 * ca.dot(q[1:4], ca.mtimes(K, q[1:4]))))
    kin = model.add(MTF(f"{name}.qdot", lambda s: 0.5 * quat_rate_matrix_left(s["q"]), 3, 4,
                        signal_inputs=("q",)))
    model.connect_signal(spring, "x", kin, "q")
    model.bond(jrel, kin.port("p1"))
    model.bond(kin.port("p2"), spring)
    return spring


@dataclass(frozen=True)
class JointSpring:
    """A rotational spring-damper on a joint's relative rotation (parent-frame axes).

    Parameters
    ----------
    stiffness : float, array_like or casadi.SX
        Rotational stiffness (N m/rad): a scalar, 3 diagonal values or a 3x3 matrix.
    damping : float, array_like or casadi.SX
        Rotational damping (N m s/rad), the same shapes.

    Examples
    --------
    >>> JointSpring(stiffness=2.0).damping
    0.0
    """
    stiffness: object = 0.0
    damping: object = 0.0


@dataclass(frozen=True)
class SoftConstraint:
    """A stiff spring + damper in place of a rigid translational constraint (singular
    perturbation, `bondgraph.operations.soften`).

    Parameters
    ----------
    stiffness : float or casadi.SX
        Spring constant (N/m).
    damping : float or casadi.SX
        Damping constant (N s/m).

    Examples
    --------
    >>> SoftConstraint(1e5, 300.0).stiffness
    100000.0
    """
    stiffness: object
    damping: object


def spherical_joint(model: Model, name: str, parent, child, r_parent, r_child,
                    spring: JointSpring | None = None, soft: SoftConstraint | None = None) -> dict:
    """Spherical joint at parent point r_parent == child point r_child (body frames).

    Parameters
    ----------
    model : Model
        The bond graph to add to.
    name : str
        Prefix of the joint's elements.
    parent, child : body-like
        The two bodies (`Ground`, `RigidBody`, `HingedBody`).
    r_parent, r_child : array_like
        The joint point in each body's frame (m).
    spring : JointSpring, optional
        Rotational spring-damper on the relative rotation; None: a free ball joint.
    soft : SoftConstraint, optional
        Softens the translational constraint; None: rigid.

    Returns
    -------
    dict
        ``constraint`` (the bond), and ``soft`` (the C and R elements) and ``spring`` (the
        spring's C element) when asked for.

    Examples
    --------
    >>> import numpy as np
    >>> from pilotbdft.bondgraph import Model
    >>> from pilotbdft.mechanics import Ground, RigidBody
    >>> m = Model("pendulum")
    >>> bob = RigidBody(m, "bob", 1.0, np.eye(3) * 0.01, com=(0, -0.5, 0))
    >>> parts = spherical_joint(m, "j", Ground(m), bob, (0, 0, 0), (0, 0, 0),
    ...                         JointSpring(stiffness=2.0, damping=0.1))
    >>> sorted(parts)
    ['constraint', 'spring']
    """
    bond = model.bond(parent.point(f"{name}", r_parent), child.point(f"{name}", r_child),
                      name=f"{name}.constraint")
    out = {"constraint": bond}
    if soft is not None:
        out["soft"] = soften(model, bond, soft.stiffness, soft.damping, name=f"{name}.soft")
    if spring is not None:
        out["spring"] = rotational_spring(model, name, parent, child, spring.stiffness,
                                          spring.damping)
    return out
