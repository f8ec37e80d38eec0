"""Rigid bodies as multibond graphs (Newton-Euler), built only from engine elements.

Translation is written in the reference (airframe) frame, where the momentum needs no
gyroscopic term; rotation in body axes with the Euler junction structure (EJS). The
frames meet through modulated transformers (MTF) driven by the attitude signal:

    v_P = v_G + R (w_b x r_P)          (point velocity, reference frame)
    h_b' = tau_b - w_b x h_b           (EJS: MGY with modulus [h]x / 2, wired both ways)
    q'   = q (x) (0, w_b) / 2          (attitude quaternion, an Integrator signal state)

The body frame origin may differ from the COM (e.g. at a joint centre, as in MoBL-ARMS).
A body in the graph exposes `point(name, r)` (a 1-junction of the point's velocity) and
`angular()` (a 1-junction of its angular velocity in the reference frame).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from pilotbdft.bondgraph import (GY, MTF, TF, BondGraphError, C, I, Integrator, Model, MSe, One, R,
                                 Se, Sf, Zero)
from pilotbdft.mechanics.rotations import (axis_angle_matrix, np_matrix_to_quat, quat_rate_body,
                                           quat_to_matrix, skew)


def _is_sym(*values):
    return any(isinstance(v, (ca.SX, ca.MX)) for v in values)


def _vec(v):
    """A 3-vector as numbers, or as a CasADi column when symbolic."""
    return ca.reshape(v, 3, 1) if _is_sym(v) else np.asarray(v, float).ravel()


def _diff(a, b):
    """a - b for 3-vectors, numbers or CasADi."""
    if _is_sym(a, b):
        return ca.reshape(ca.SX(a), 3, 1) - ca.reshape(ca.SX(b), 3, 1)
    return np.asarray(a, float) - np.asarray(b, float)


def _affine(o, Rm, r):
    """o + R r for numbers or CasADi expressions (a point of a body in the reference frame)."""
    if _is_sym(o, Rm, r):
        return ca.reshape(ca.SX(o), 3, 1) + ca.mtimes(ca.SX(Rm), ca.reshape(ca.SX(r), 3, 1))
    return np.asarray(o, float) + np.asarray(Rm, float) @ np.asarray(r, float)


def _check_inertia(model, name, mass, inertia):
    """Checks the (nominal) mass and inertia; returns the inertia as a 3x3 law (symbolic
    when the data are parameters)."""
    J = np.asarray(model.nominal(inertia), float).reshape(3, 3)
    mass_n = model.nominal(mass)
    if not np.isfinite(mass_n) or mass_n <= 0:
        raise BondGraphError(f"{name}: mass must be positive, got {mass_n}")
    if not np.allclose(J, J.T, atol=1e-12) or np.min(np.linalg.eigvalsh(J)) <= 0:
        raise BondGraphError(f"{name}: inertia must be symmetric positive definite")
    return ca.reshape(inertia, 3, 3) if _is_sym(inertia) else J


def _translational_loads(model, name, mass, jv, gravity, frame_accel):
    """Gravity m g and the d'Alembert force -m a(t) of the accelerating reference frame,
    as effort sources on the body's (reference-frame) velocity junction."""
    if gravity is not None:
        weight = (ca.SX(mass) * ca.reshape(ca.SX(gravity), 3, 1) if _is_sym(mass, gravity)
                  else mass * np.asarray(gravity, float))
        model.bond(model.add(Se(f"{name}.gravity", weight, size=3)), jv)
    if frame_accel is not None:
        dal = model.add(MSe(f"{name}.inertial_force", lambda s: -mass * s["a"], size=3,
                            signal_inputs=("a",)))
        model.connect_signal(frame_accel, "u", dal, "a")
        model.bond(dal, jv)


class _Frame:
    """What a body-like object offers to joints and muscles: `point(name, r)` (a junction
    or source carrying the velocity of body point r), `angular()` (the angular velocity in
    the reference frame) and `position(r)` (the initial position of body point r)."""

    def _point_junction(self, name, r, arm, rotation_junction):
        """v_P = v_G + (rotation part through the MTF `arm`): a 0-junction sums the two; a
        1-junction behind it carries v_P so that any bond attached to the point, whatever
        its direction, has flow v_P."""
        zsum = self.model.add(Zero(f"{self.name}.pt_{name}", 3))
        self.model.bond(self.jv, zsum)
        self.model.bond(rotation_junction, arm.port("p1"))
        self.model.bond(arm.port("p2"), zsum)
        jp = self.model.add(One(f"{self.name}.v_{name}", 3))
        self.model.bond(zsum, jp)
        self._points[name] = r
        return jp


class Ground(_Frame):
    """The (airframe) reference: fixed points and zero angular velocity as flow sources."""

    def __init__(self, model: Model, name="airframe"):
        self.model, self.name = model, name
        self._n = 0

    def point(self, name, r=None):
        self._n += 1
        return self.model.add(Sf(f"{self.name}.{name}", np.zeros(3), size=3))

    def angular(self):
        self._n += 1
        return self.model.add(Sf(f"{self.name}.w{self._n}", np.zeros(3), size=3))

    def rotation(self):
        return ca.SX.eye(3)

    def position(self, r):
        return _vec(r)


class RigidBody(_Frame):
    """A free rigid body. `com` and points are in the body frame; `R0`, `origin0` give its
    initial attitude and origin position in the reference frame. Mass, inertia, COM, R0 and
    origin0 may be CasADi expressions of model parameters; the attributes `mass`, `com`,
    `R0`, `origin0` then hold their nominal numbers (for initial states) and the laws use
    the expressions."""

    def __init__(self, model: Model, name, mass, inertia, com=(0, 0, 0), R0=np.eye(3),
                 origin0=(0, 0, 0), gravity=None, frame_accel=None):
        J = _check_inertia(model, name, mass, inertia)
        self.model, self.name = model, name
        self.mass = float(model.nominal(mass))
        self._com, self._R0, self._origin0 = _vec(com), R0, _vec(origin0)
        self.com = np.asarray(model.nominal(self._com), float).ravel()
        self.R0 = np.asarray(model.nominal(R0), float).reshape(3, 3)
        self.origin0 = np.asarray(model.nominal(self._origin0), float).ravel()
        add = model.add
        n = lambda s: f"{name}.{s}"
        self.jv = add(One(n("v"), 3))
        self.jw = add(One(n("w"), 3))
        self.m_el = add(I(n("m"), mass, size=3))
        self.J_el = add(I(n("J"), J, size=3))
        model.bond(self.jv, self.m_el)
        model.bond(self.jw, self.J_el)
        # Euler junction structure: net effort on jw is (X - X^T) w = h x w with X = [h]x / 2
        ejs = add(GY(n("ejs"), lambda s: 0.5 * skew(s["h"]), 3, 3, signal_inputs=("h",)))
        model.connect_signal(self.J_el, "x", ejs, "h")
        model.bond(self.jw, ejs.port("p1"))
        model.bond(ejs.port("p2"), self.jw)
        self.att = add(Integrator(n("attitude"), 4, lambda q, s: quat_rate_body(q, s["w"]),
                                  init=np_matrix_to_quat(self.R0), signal_inputs=("w",),
                                  output=quat_to_matrix))
        model.connect_signal(self.J_el, "f", self.att, "w")
        self.pos = add(Integrator(n("position"), 3, lambda x, s: s["v"],
                                  init=self.origin0 + self.R0 @ self.com, signal_inputs=("v",)))
        model.connect_signal(self.m_el, "f", self.pos, "v")
        _translational_loads(model, name, mass, self.jv, gravity, frame_accel)
        self._w0 = None
        self._points = {}

    # ------------------------------------------------------------------ ports
    def rotation_signal(self, element, input_name="R"):
        self.model.connect_signal(self.att, "x", element, input_name)

    def point(self, name, r):
        """1-junction carrying the reference-frame velocity of body-frame point r."""
        if name in self._points:
            raise BondGraphError(f"{self.name}: point '{name}' already defined")
        rc = _diff(r, self._com)
        tf = self.model.add(MTF(f"{self.name}.arm_{name}", lambda s: -ca.mtimes(s["R"], skew(rc)),
                                3, 3, signal_inputs=("R",), invertible=False))
        self.rotation_signal(tf)
        return self._point_junction(name, r, tf, self.jw)

    def angular(self):
        """1-junction carrying the angular velocity in the reference frame."""
        if self._w0 is None:
            tf = self.model.add(MTF(f"{self.name}.w_ref", lambda s: s["R"], 3, 3,
                                    signal_inputs=("R",)))
            self.rotation_signal(tf)
            self._w0 = self.model.add(One(f"{self.name}.w0", 3))
            self.model.bond(self.jw, tf.port("p1"))
            self.model.bond(tf.port("p2"), self._w0)
        return self._w0

    def rotation(self):
        return self.R0

    def position(self, r):
        """Reference-frame position of body point r in the initial pose (R0, origin0)."""
        return _affine(self._origin0, self._R0, r)


@dataclass(frozen=True)
class MassProperties:
    """A body's mass, inertia about its COM and COM position (numbers or CasADi expressions).

    Parameters
    ----------
    mass : float or casadi.SX
        Mass (kg).
    inertia : array_like or casadi.SX
        3x3 inertia about the COM, body axes (kg m^2).
    com : array_like or casadi.SX
        COM in the body frame (m).

    Examples
    --------
    >>> MassProperties(1.0, np.eye(3) * 0.01).com
    (0, 0, 0)
    """
    mass: object
    inertia: object
    com: object = (0, 0, 0)


@dataclass(frozen=True)
class Hinge:
    """A hinge about a fixed reference-frame axis, with a centring spring and a damper.

    Parameters
    ----------
    axis : array_like
        Hinge axis, reference frame (normalised on use).
    pivot : array_like or casadi.SX
        Initial pivot position, reference frame (m); also the body frame's origin.
    stiffness : float or casadi.SX
        Centring spring on the hinge angle (N m/rad).
    damping : float or casadi.SX
        Damper on the hinge rate (N m s/rad).
    angle0 : float
        Initial hinge angle (rad).

    Examples
    --------
    >>> Hinge((1, 0, 0), (0, 0, 0), stiffness=5.0, damping=0.1).angle0
    0.0
    """
    axis: object
    pivot: object
    stiffness: object
    damping: object
    angle0: float = 0.0


class HingedBody(_Frame):
    """A body that rotates about a fixed reference-frame axis through its pivot (e.g. a
    cyclic stick). The rotational constraint is exact: one angular DOF with the body's
    inertia about the axis through the COM; translation is free so the pivot can be held
    rigidly or by a stiff spring (singular perturbation). A centring spring and damper act
    on the hinge angle (its C element's state is the angle, rad).

    Parameters
    ----------
    model : Model
        The bond graph to add to.
    name : str
        Prefix of the body's elements.
    body : MassProperties
        Mass, inertia and COM (body frame, origin at the pivot).
    hinge : Hinge
        Axis, pivot, spring, damper and initial angle.
    gravity : array_like, optional
        Gravity vector (m/s^2, reference frame); None: none.
    frame_accel : Input, optional
        The reference frame's acceleration (d'Alembert force -m a); None: none.

    Examples
    --------
    >>> from pilotbdft.bondgraph import Model
    >>> m = Model("stick")
    >>> stick = HingedBody(m, "stick", MassProperties(0.5, np.eye(3) * 1e-3, (0, 0, 0.3)),
    ...                    Hinge((1, 0, 0), (0, 0, 0), stiffness=5.0, damping=0.1))
    >>> stick.spring.name
    'stick.spring'
    """

    def __init__(self, model: Model, name, body: MassProperties, hinge: Hinge, gravity=None,
                 frame_accel=None):
        mass, inertia, com = body.mass, body.inertia, body.com
        axis, pivot0, angle0 = hinge.axis, hinge.pivot, hinge.angle0
        J = _check_inertia(model, name, mass, inertia)
        self.model, self.name = model, name
        self.mass = float(model.nominal(mass))
        self.axis = np.asarray(axis, float) / np.linalg.norm(axis)
        self._com, self._pivot0 = _vec(com), _vec(pivot0)
        self.com = np.asarray(model.nominal(self._com), float).ravel()
        self.pivot0 = np.asarray(model.nominal(self._pivot0), float).ravel()
        add, n = model.add, (lambda s: f"{name}.{s}")
        self.jth = add(One(n("theta_dot"), 1))
        J_axis = (ca.mtimes([ca.DM(self.axis).T, J, ca.DM(self.axis)]) if _is_sym(J)
                  else float(self.axis @ J @ self.axis))
        self.J_el = add(I(n("J_axis"), J_axis))
        self.spring = add(C(n("spring"), hinge.stiffness, init=angle0))
        self.damper = add(R(n("damper"), hinge.damping))
        for el in (self.J_el, self.spring, self.damper):
            model.bond(self.jth, el)
        self.jv = add(One(n("v"), 3))
        self.m_el = add(I(n("m"), mass, size=3))
        model.bond(self.jv, self.m_el)
        R0 = np.array(ca.DM(axis_angle_matrix(self.axis, angle0)))
        self.pos = add(Integrator(n("position"), 3, lambda x, s: s["v"],
                                  init=self.pivot0 + R0 @ self.com, signal_inputs=("v",)))
        model.connect_signal(self.m_el, "f", self.pos, "v")
        _translational_loads(model, name, mass, self.jv, gravity, frame_accel)
        self._w0 = None
        self._points = {}

    def rotation_expr(self, theta):
        return axis_angle_matrix(self.axis, theta)

    def point(self, name, r):
        """1-junction: velocity of body point r (body frame, origin at the pivot)."""
        rc = _diff(r, self._com)
        a = self.axis
        tf = self.model.add(MTF(f"{self.name}.arm_{name}",
                                lambda s: ca.cross(ca.DM(a), ca.mtimes(self.rotation_expr(s["theta"]), rc)),
                                1, 3, signal_inputs=("theta",)))
        self.model.connect_signal(self.spring, "x", tf, "theta")
        return self._point_junction(name, r, tf, self.jth)

    def angular(self):
        if self._w0 is None:
            tf = self.model.add(TF(f"{self.name}.w_ref", self.axis.reshape(3, 1), 1, 3))
            self._w0 = self.model.add(One(f"{self.name}.w0", 3))
            self.model.bond(self.jth, tf.port("p1"))
            self.model.bond(tf.port("p2"), self._w0)
        return self._w0

    def position(self, r):
        return _affine(self._pivot0, np.eye(3), r)
