"""The leaf of kinematic invariants (bondgraph/invariant_leaf.py) against closed forms: a
unit vector's circle, a quaternion's sphere (the model's attitudes and joint rotations),
and the refusal of invariants that are not of kinematic form."""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.invariant_leaf import invariant_leaf


def _eq(xdot_fn, nx, nu=1):
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", 1)
    return SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot_fn(x, u), nx=nx), np.zeros(1)


def test_unit_vector_leaf_is_the_circle():
    """Pendulum with (c, s) = (cos phi, sin phi): the leaf of (1, 0) is c^2 + s^2 = 1.
    The equilibrium's null space sees only c (d(c^2 + s^2) = (2, 0) there), so s must be
    added by the search. On the circle the gap is zero to the RK4 error; off it, it is the
    closed-form distance along the eliminated coordinate."""
    eq, p = _eq(lambda x, u: ca.vertcat(-x[1] * x[2], x[0] * x[2],
                                       -40 * x[1] - 2 * x[2] + u[0] * x[0]), 3)
    leaf = invariant_leaf(eq, p, np.array([1.0, 0.0, 0.0]), steps=8)
    assert leaf.count == 1 and set(leaf.states) == {0, 1}
    assert abs(leaf.gap([np.cos(0.05), np.sin(0.05), 3.0], p)[0]) < 1e-12
    fine = invariant_leaf(eq, p, np.array([1.0, 0.0, 0.0]), steps=16)
    for phi in (0.4, -1.0):   # longer paths: RK4's error shows, and falls at 4th order
        x = [np.cos(phi), np.sin(phi), 3.0]
        assert abs(fine.gap(x, p)[0]) < abs(leaf.gap(x, p)[0]) / 10 < 1e-4 * abs(phi) ** 5
    c, s = 0.9, 0.3
    e = int(leaf.eliminated[0])
    expect = c - np.sqrt(1 - s ** 2) if e == 0 else s - np.sqrt(1 - c ** 2)
    assert leaf.gap([c, s, 0.0], p)[0] == pytest.approx(expect, abs=1e-7)   # RK4, as above


def test_quaternion_leaf_is_the_sphere():
    """A rigid body's attitude q' = Q(q) w / 2 (w: angular velocity states, driven by the
    input): |q| is conserved. (Nothing depends on q here, so at rest every direction of q
    looks conserved to first order: the kinematic states are named.) From a generic unit q_ref, the gap vanishes at other unit
    quaternions near it and equals q_E - sqrt(1 - |q_K|^2) (closed form, the sign of q_ref's
    component) off the sphere."""
    def xdot(x, u):
        q, w = x[:4], x[4:]
        Q = ca.vertcat(ca.horzcat(-q[1], -q[2], -q[3]), ca.horzcat(q[0], -q[3], q[2]),
                       ca.horzcat(q[3], q[0], -q[1]), ca.horzcat(-q[2], q[1], q[0]))
        return ca.vertcat(0.5 * ca.mtimes(Q, w), -3 * w + u)
    eq, p = _eq(xdot, 7, nu=3)
    rng = np.random.default_rng(1)
    q_ref = rng.standard_normal(4)
    q_ref /= np.linalg.norm(q_ref)
    leaf = invariant_leaf(eq, p, np.concatenate([q_ref, np.zeros(3)]), states=[0, 1, 2, 3],
                          count=1, steps=8)
    assert leaf.count == 1 and set(leaf.states) == {0, 1, 2, 3}
    e = int(leaf.eliminated[0])
    for _ in range(3):
        q = q_ref + 0.1 * rng.standard_normal(4)
        q /= np.linalg.norm(q)
        assert abs(leaf.gap(np.concatenate([q, rng.standard_normal(3)]), p)[0]) < 1e-9
        off = q * 1.01
        kept = np.delete(off, e)
        expect = off[e] - np.sign(q_ref[e]) * np.sqrt(1 - kept @ kept)
        assert leaf.gap(np.concatenate([off, np.zeros(3)]), p)[0] == pytest.approx(expect, rel=1e-7)


def test_refuses_a_wrong_count():
    """Asked for more invariants than the rates have, it says so."""
    eq, p = _eq(lambda x, u: ca.vertcat(-x[1] * x[2], x[0] * x[2],
                                       -40 * x[1] - 2 * x[2] + u[0] * x[0]), 3)
    with pytest.raises(BondGraphError, match="invariants"):
        invariant_leaf(eq, p, np.array([1.0, 0.0, 0.0]), count=2)
