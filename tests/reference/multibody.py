"""Maximal-coordinate constrained multibody reference (numpy/scipy only).

An independent second formalism for the pilot's arm on the cyclic stick: every body -
including the stick - is a free 6-DOF rigid body with Newton-Euler equations, joined by
exact holonomic constraints whose forces are Lagrange multipliers solved from the
acceleration-level constraint equations (index-1 form), with Baumgarte stabilisation of
the position and velocity drift. Nothing here imports or copies the bond-graph engine
or ``pilotbdft.mechanics``; only the parameter data (``PilotParams``) is shared.

Coordinates of body i (13 numbers)::

    r_i  COM position, reference (airframe) frame          [m]
    q_i  attitude quaternion (w, x, y, z), Hamilton, R(q) maps body -> reference
    v_i  COM velocity, reference frame                      [m/s]
    w_i  angular velocity, BODY frame                       [rad/s]

Equations of motion (generalised velocity u_i = (v_i, w_i))::

    m_i v_i'                = F_i            + (G^T lam)_v
    J_i w_i' + w_i x J_i w_i = tau_i (body)  + (G^T lam)_w
    q_i'                    = q_i (x) (0, w_i) / 2
    G u' = -gamma - 2 a Phi' - b^2 Phi                     (Baumgarte)

where Phi(r, q) = 0 are the constraints, Phi' = G u and Phi'' = G u' + gamma. With the
block-diagonal, constant mass matrix M the multipliers follow from the Schur complement
(G M^-1 G^T) lam = rhs - G M^-1 f.

Constraint types (a body given as ``None`` is the fixed reference frame):

* :class:`PointConstraint` - body A point == body B point (spherical joint, 3 rows);
* :class:`PerpendicularConstraint` - axis a of A perpendicular to axis b of B (1 row);
* :func:`hinge` - a revolute joint to the reference frame = point + 2 perpendiculars.

Force elements: uniform gravity, :class:`RotationalSpringDamper` (quaternion-potential
spring V = 2 v^T diag(K) v on the relative rotation from rest plus a viscous damper, in
the parent's axes) and :class:`HingeSpringDamper` (torque -k theta - c theta' about a
fixed axis). Their torques are derived here from the potentials (see
``RotationalSpringDamper.torques``), and the tests check them against finite
differences of the potential.

The arm + stick of ``pilotbdft`` (4-DOF closed loop) is set up by
:func:`arm_system` and integrated by :func:`simulate_arm_reference`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

__all__ = [
    "Body", "PointConstraint", "PerpendicularConstraint", "hinge", "RotationalSpringDamper",
    "HingeSpringDamper", "MultibodySystem", "ArmReference", "arm_system",
    "arm_initial_state", "simulate_arm_reference", "quat_to_rot", "rot_to_quat",
]


# ----------------------------------------------------------------------- rotations
_I3 = np.eye(3)


def _cross(a, b):
    """a x b for 3-vectors (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _hat(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def quat_to_rot(q) -> np.ndarray:
    """Rotation matrix of the quaternion q = (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


def rot_to_quat(R) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix, from its largest diagonal term."""
    R = np.asarray(R, float)
    d = np.array([1 + R[0, 0] + R[1, 1] + R[2, 2], 1 + R[0, 0] - R[1, 1] - R[2, 2],
                  1 - R[0, 0] + R[1, 1] - R[2, 2], 1 - R[0, 0] - R[1, 1] + R[2, 2]])
    k = int(np.argmax(d))
    s = math.sqrt(max(d[k], 0.0)) * 2.0  # = 4 |q_k|
    if k == 0:
        q = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        q = [(R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s]
    else:
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4]
    q = np.array(q) / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _rotvec(phi) -> np.ndarray:
    """exp([phi]x) by Rodrigues' formula."""
    phi = np.asarray(phi, float)
    th = float(np.linalg.norm(phi))
    if th < 1e-300:
        return np.eye(3)
    K = _hat(phi / th)
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


# -------------------------------------------------------------------------- bodies
@dataclass
class Body:
    """Rigid body. ``com`` is the COM in the body frame (whose origin may be elsewhere,
    e.g. at a joint centre); ``inertia`` is about the COM in body axes. Points of a body
    are always given in its frame, relative to the frame origin."""
    name: str
    mass: float
    inertia: np.ndarray
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    index: int = -1  # set by MultibodySystem

    def __post_init__(self):
        self.inertia = np.asarray(self.inertia, float).reshape(3, 3)
        self.com = np.asarray(self.com, float)


class _Kin:
    """Kinematic quantities of all bodies at one state (filled by MultibodySystem)."""

    def __init__(self, r, q, v, w):
        self.r, self.q, self.v, self.w = r, q, v, w
        self.R = [quat_to_rot(qi) for qi in q]
        self.w_ref = [Ri @ wi for Ri, wi in zip(self.R, w)]

    # ground (None) is at rest with R = I
    def rot(self, b):
        return np.eye(3) if b is None else self.R[b.index]

    def omega_ref(self, b):
        return np.zeros(3) if b is None else self.w_ref[b.index]

    def omega_body(self, b):
        return np.zeros(3) if b is None else self.w[b.index]

    def point(self, b, p):
        """Reference-frame position of body point p (body frame, from the frame origin)."""
        if b is None:
            return np.asarray(p, float)
        return self.r[b.index] + self.R[b.index] @ (p - b.com)

    def point_velocity(self, b, p):
        if b is None:
            return np.zeros(3)
        return self.v[b.index] + self.R[b.index] @ _cross(self.w[b.index], p - b.com)


# --------------------------------------------------------------------- constraints
class PointConstraint:
    """Spherical joint: point ``pa`` of body A coincides with point ``pb`` of body B.

    Phi   = r_A + R_A rho_A - r_B - R_B rho_B,   rho = p - com (body frame)
    Phi'  = v_A - R_A [rho_A]x w_A - (same for B)
    gamma = R_A (w_A x (w_A x rho_A)) - R_B (w_B x (w_B x rho_B))
    """
    rows = 3

    def __init__(self, name, body_a, pa, body_b, pb):
        self.name, self.a, self.b = name, body_a, body_b
        self.pa, self.pb = np.asarray(pa, float), np.asarray(pb, float)

    def evaluate(self, k: _Kin, G, row):
        phi = k.point(self.a, self.pa) - k.point(self.b, self.pb)
        gamma = np.zeros(3)
        for body, p, sign in ((self.a, self.pa, 1.0), (self.b, self.pb, -1.0)):
            if body is None:
                continue
            i, R, w = body.index, k.R[body.index], k.w[body.index]
            rho = p - body.com
            G[row:row + 3, 6 * i:6 * i + 3] += sign * _I3
            G[row:row + 3, 6 * i + 3:6 * i + 6] += -sign * R @ _hat(rho)
            gamma += sign * R @ _cross(w, _cross(w, rho))
        return phi, gamma


class PerpendicularConstraint:
    """Axis ``ea`` of body A stays perpendicular to axis ``eb`` of body B (body frames).

    Phi = a . b (reference-frame axes), Phi' = (a x b) . (W_A - W_B),
    gamma = [(W_A x a) x b + a x (W_B x b)] . (W_A - W_B), W = reference-frame rates.
    """
    rows = 1

    def __init__(self, name, body_a, ea, body_b, eb):
        self.name, self.a, self.b = name, body_a, body_b
        self.ea, self.eb = np.asarray(ea, float), np.asarray(eb, float)

    def evaluate(self, k: _Kin, G, row):
        a, b = k.rot(self.a) @ self.ea, k.rot(self.b) @ self.eb
        Wa, Wb = k.omega_ref(self.a), k.omega_ref(self.b)
        axb = _cross(a, b)
        for body, sign in ((self.a, 1.0), (self.b, -1.0)):
            if body is not None:
                i = body.index
                G[row, 6 * i + 3:6 * i + 6] += sign * axb @ k.R[i]
        gamma = (_cross(_cross(Wa, a), b) + _cross(a, _cross(Wb, b))) @ (Wa - Wb)
        return np.array([a @ b]), np.array([gamma])


def _perpendicular_pair(u):
    """Two unit vectors p1, p2 with (p1, p2, u) right-handed and orthonormal."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    t = np.eye(3)[int(np.argmin(np.abs(u)))]
    p1 = _cross(u, t)
    p1 /= np.linalg.norm(p1)
    return p1, _cross(u, p1)


def hinge(name, body, pivot_in_body, axis_in_body, pivot_ref, axis_ref):
    """Revolute joint of ``body`` to the reference frame: the body point stays at
    ``pivot_ref`` and its axis stays along ``axis_ref`` (two perpendicularity rows
    against two reference vectors normal to the axis). 5 constraint rows."""
    p1, p2 = _perpendicular_pair(axis_ref)
    return [PointConstraint(f"{name}.point", body, pivot_in_body, None, pivot_ref),
            PerpendicularConstraint(f"{name}.axis1", body, axis_in_body, None, p1),
            PerpendicularConstraint(f"{name}.axis2", body, axis_in_body, None, p2)]


# -------------------------------------------------------------------- force elements
class RotationalSpringDamper:
    """Spring + damper on the rotation of ``child`` relative to ``parent`` (None = the
    reference frame), components in the parent's axes.

    R_dev = R_p^T R_c R_rest^T, R_rest = R_p0^T R_c0 (rest); q_dev = (w, v), w >= 0.
    V = 2 v^T diag(K) v.
    A virtual rotation dphi (reference axes) of the child gives R_dev -> exp([R_p^T dphi]x)
    R_dev, i.e. dq = (0, R_p^T dphi) (x) q / 2, dv = (w I - [v]x) R_p^T dphi / 2, so
    dV = 4 v^T K dv = -tau . dphi with

        tau (parent axes) = -2 (w K v + v x (K v))   (torque on the child; -tau on the parent)

    (V depends only on the relative rotation, so the torques on the two bodies cancel.)
    Damper: tau_d = -diag(C) R_p^T (W_c - W_p) (parent axes), +R_p tau_d on the child.
    """

    def __init__(self, name, parent, child, K, C, R_rest):
        self.name, self.parent, self.child = name, parent, child
        self.K = np.broadcast_to(np.asarray(K, float), (3,)).copy()
        self.C = np.broadcast_to(np.asarray(C, float), (3,)).copy()
        self.R_rest = np.asarray(R_rest, float)

    def deviation(self, Rp, Rc):
        return rot_to_quat(Rp.T @ Rc @ self.R_rest.T)

    def potential_from(self, Rp, Rc):
        v = self.deviation(Rp, Rc)[1:]
        return 2.0 * v @ (self.K * v)

    def spring_torque_parent_axes(self, Rp, Rc):
        q = self.deviation(Rp, Rc)
        w, v = q[0], q[1:]
        Kv = self.K * v
        return -2.0 * (w * Kv + _cross(v, Kv))

    def torques(self, k: _Kin):
        """{body: torque in the reference frame} (the reference frame itself omitted)."""
        Rp, Rc = k.rot(self.parent), k.rot(self.child)
        tau = self.spring_torque_parent_axes(Rp, Rc)
        w_rel = Rp.T @ (k.omega_ref(self.child) - k.omega_ref(self.parent))
        tau_ref = Rp @ (tau - self.C * w_rel)
        return [(self.child, tau_ref), (self.parent, -tau_ref)]

    def potential(self, k: _Kin):
        return self.potential_from(k.rot(self.parent), k.rot(self.child))

    def dissipation(self, k: _Kin):
        Rp = k.rot(self.parent)
        w_rel = Rp.T @ (k.omega_ref(self.child) - k.omega_ref(self.parent))
        return float(w_rel @ (self.C * w_rel))


class HingeSpringDamper:
    """Torque (-k theta - c theta') u on ``body`` about the fixed reference axis u, with
    theta the rotation of the body about u from its rest attitude R0 (theta = 0 at R0):
    theta = atan2(p2 . R R0^T p1, p1 . R R0^T p1) for (p1, p2, u) orthonormal. Valid for
    a body held in a hinge along u (then R R0^T is a pure rotation about u)."""

    def __init__(self, name, body, axis, k, c, R0=np.eye(3)):
        self.name, self.body = name, body
        self.u = np.asarray(axis, float) / np.linalg.norm(axis)
        self.p1, self.p2 = _perpendicular_pair(self.u)
        self.k, self.c, self.R0 = float(k), float(c), np.asarray(R0, float)

    def angle(self, k: _Kin):
        Rr = k.rot(self.body) @ self.R0.T
        return math.atan2(self.p2 @ Rr @ self.p1, self.p1 @ Rr @ self.p1)

    def rate(self, k: _Kin):
        return float(self.u @ k.omega_ref(self.body))

    def torques(self, k: _Kin):
        return [(self.body, (-self.k * self.angle(k) - self.c * self.rate(k)) * self.u)]

    def potential(self, k: _Kin):
        return 0.5 * self.k * self.angle(k) ** 2

    def dissipation(self, k: _Kin):
        return self.c * self.rate(k) ** 2


# -------------------------------------------------------------------------- system
class MultibodySystem:
    """Bodies + constraints + force elements; state y = [r, q, v, w] of all bodies
    (3n, 4n, 3n, 3n numbers)."""

    def __init__(self, bodies, constraints, forces=(), gravity=(0.0, 0.0, 0.0),
                 baumgarte=(20.0, 20.0)):
        self.bodies = list(bodies)
        for i, b in enumerate(self.bodies):
            b.index = i
        self.constraints = list(constraints)
        self.forces = list(forces)
        self.gravity = np.asarray(gravity, float)
        self.n = len(self.bodies)
        self.nc = sum(c.rows for c in self.constraints)
        # Baumgarte: the constraint error obeys Phi'' + 2 alpha Phi' + beta^2 Phi = 0
        # (alpha = beta: critically damped decay at rate beta [1/s]).
        self.alpha, self.beta = map(float, baumgarte)
        Minv = np.zeros((6 * self.n, 6 * self.n))
        for i, b in enumerate(self.bodies):
            Minv[6 * i:6 * i + 3, 6 * i:6 * i + 3] = np.eye(3) / b.mass
            Minv[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = np.linalg.inv(b.inertia)
        self.Minv = Minv
        self.nfev = 0

    # ---------------------------------------------------------------- state layout
    def split(self, y):
        n = self.n
        y = np.asarray(y, float)
        r = y[:3 * n].reshape(n, 3)
        q = y[3 * n:7 * n].reshape(n, 4)
        v = y[7 * n:10 * n].reshape(n, 3)
        w = y[10 * n:13 * n].reshape(n, 3)
        return r, q, v, w

    def pack(self, r, q, v, w):
        return np.concatenate([np.ravel(r), np.ravel(q), np.ravel(v), np.ravel(w)])

    def kin(self, y) -> _Kin:
        return _Kin(*self.split(y))

    def constraint_terms(self, k: _Kin):
        G = np.zeros((self.nc, 6 * self.n))
        phi, gamma = np.zeros(self.nc), np.zeros(self.nc)
        row = 0
        for c in self.constraints:
            p, g = c.evaluate(k, G, row)
            phi[row:row + c.rows], gamma[row:row + c.rows] = p, g
            row += c.rows
        return G, phi, gamma

    def velocities(self, k: _Kin):
        return np.concatenate([np.concatenate([k.v[i], k.w[i]]) for i in range(self.n)])

    def applied(self, k: _Kin):
        """Generalised applied forces f = [F_i (reference), tau_i (body) - w x J w]."""
        f = np.zeros(6 * self.n)
        for i, b in enumerate(self.bodies):
            f[6 * i:6 * i + 3] = b.mass * self.gravity
            w = k.w[i]
            f[6 * i + 3:6 * i + 6] = -_cross(w, b.inertia @ w)
        for el in self.forces:
            for body, tau_ref in el.torques(k):
                if body is not None:
                    i = body.index
                    f[6 * i + 3:6 * i + 6] += k.R[i].T @ tau_ref
        return f

    def rhs(self, t, y):
        """dy/dt. The quaternions are not renormalised (R(q) normalises internally);
        with DOP853 at rtol 1e-10 their norm drifts by < 1e-12 over seconds."""
        self.nfev += 1
        k = self.kin(y)
        G, phi, gamma = self.constraint_terms(k)
        u = self.velocities(k)
        f = self.applied(k)
        dphi = G @ u
        target = -gamma - 2 * self.alpha * dphi - self.beta ** 2 * phi
        MG = self.Minv @ G.T
        lam = np.linalg.solve(G @ MG, target - G @ (self.Minv @ f))
        du = self.Minv @ f + MG @ lam
        du = du.reshape(self.n, 6)
        qdot = np.empty((self.n, 4))
        for i in range(self.n):
            q, w = k.q[i], k.w[i]
            # q (x) (0, w) / 2
            qdot[i, 0] = -0.5 * q[1:] @ w
            qdot[i, 1:] = 0.5 * (q[0] * w + _cross(q[1:], w))
        return self.pack(k.v, qdot, du[:, :3], du[:, 3:])

    # ---------------------------------------------------------------- diagnostics
    def violation(self, y):
        """(|Phi|, |Phi'|) - position [m-ish] and velocity constraint residual norms."""
        k = self.kin(y)
        G, phi, _ = self.constraint_terms(k)
        return float(np.linalg.norm(phi)), float(np.linalg.norm(G @ self.velocities(k)))

    def kinetic_energy(self, y):
        _, _, v, w = self.split(y)
        return float(sum(0.5 * b.mass * v[i] @ v[i] + 0.5 * w[i] @ b.inertia @ w[i]
                         for i, b in enumerate(self.bodies)))

    def energy(self, y):
        """Kinetic + gravity (-m g . r) + spring potentials."""
        k = self.kin(y)
        e = self.kinetic_energy(y)
        for i, b in enumerate(self.bodies):
            e -= b.mass * self.gravity @ k.r[i]
        return e + sum(el.potential(k) for el in self.forces)

    def dissipation(self, y):
        k = self.kin(y)
        return sum(el.dissipation(k) for el in self.forces)


# ------------------------------------------------------------------ the pilot's arm
def arm_system(params, damping=True, gravity=True, baumgarte=(20.0, 20.0)):
    """The passive arm on the stick: humerus, forearm and stick as free bodies;
    shoulder (humerus GH point fixed in the airframe), elbow, wrist (forearm wrist point
    == stick grip) spherical joints and the stick hinge (pivot + axis) - 14 rows on 18
    velocities, 4 DOF. Joint springs/dampers and the stick's centring spring/damper.

    Body frames are those of ``params`` (humerus origin GH, forearm origin elbow, stick
    origin at the pivot, airframe axes when centred)."""
    post, st = params.posture, params.stick
    bodies = {n: Body(n, params.bodies[n].mass, params.bodies[n].inertia, params.bodies[n].com)
              for n in ("humerus", "forearm", "stick")}
    frame = {"airframe": None, **bodies}
    cons = []
    for jn, j in params.joints.items():
        cons.append(PointConstraint(jn, frame[j.parent], j.position_in_parent,
                                    frame[j.child], j.position_in_child))
    axis = np.asarray(st.axis, float)
    cons += hinge("stick_hinge", bodies["stick"], np.zeros(3), axis, st.pivot, axis)
    forces = []
    for jn, j in params.joints.items():
        R_rest = post.pose(j.parent)[0].T @ post.pose(j.child)[0]
        forces.append(RotationalSpringDamper(jn, frame[j.parent], frame[j.child], j.stiffness,
                                             j.damping if damping else np.zeros(3), R_rest))
    forces.append(HingeSpringDamper("stick_spring", bodies["stick"], axis, st.spring,
                                    st.damping if damping else 0.0, post.pose("stick")[0]))
    g = np.asarray(params.gravity, float) if gravity else np.zeros(3)
    return MultibodySystem(list(bodies.values()), cons, forces, g, baumgarte)


def arm_initial_state(system: MultibodySystem, params, x0_pose: dict) -> np.ndarray:
    """State vector from a pose dict as given by ``PilotModel.initial_state``: keys
    ``humerus.attitude``/``forearm.attitude`` (w, x, y, z), ``humerus.position``/
    ``forearm.position`` (COM) and ``stick.spring`` (stick angle, rad); all at rest."""
    st = params.stick
    theta = float(np.ravel(x0_pose["stick.spring"])[0])
    Rs = _rotvec(np.asarray(st.axis, float) / np.linalg.norm(st.axis) * theta) @ params.posture.pose("stick")[0]
    n = system.n
    r, q = np.zeros((n, 3)), np.zeros((n, 4))
    for b in system.bodies:
        if b.name == "stick":
            q[b.index] = rot_to_quat(Rs)
            r[b.index] = np.asarray(st.pivot) + Rs @ b.com
        else:
            qq = np.asarray(x0_pose[f"{b.name}.attitude"], float)
            q[b.index] = qq / np.linalg.norm(qq)
            r[b.index] = np.asarray(x0_pose[f"{b.name}.position"], float)
    return system.pack(r, q, np.zeros((n, 3)), np.zeros((n, 3)))


@dataclass
class ArmReference:
    """Result of :func:`simulate_arm_reference` (arrays over ``t``)."""
    t: np.ndarray
    theta: np.ndarray           # stick angle [rad]
    theta_dot: np.ndarray       # [rad/s]
    position_violation: np.ndarray  # |Phi| [m] (axis rows are dimensionless, ~1e-16)
    velocity_violation: np.ndarray  # |Phi'| [m/s]
    energy: np.ndarray          # total mechanical energy [J]
    y: np.ndarray               # full states (13 n x len(t))
    system: MultibodySystem
    nfev: int
    wall_time_s: float


def simulate_arm_reference(params, x0_pose: dict, t_eval, damping=True, gravity=True,
                           method="DOP853", rtol=1e-10, atol=1e-12,
                           baumgarte=(20.0, 20.0)) -> ArmReference:
    """Integrate the arm + stick from the pose ``x0_pose`` (at rest) over ``t_eval``.

    Returns an :class:`ArmReference` with the stick angle theta(t) (the rotation about
    the hinge axis from the centred stick), its rate, the constraint residual norms and
    the total energy."""
    t_eval = np.asarray(t_eval, float)
    system = arm_system(params, damping=damping, gravity=gravity, baumgarte=baumgarte)
    y0 = arm_initial_state(system, params, x0_pose)
    tic = time.perf_counter()
    sol = solve_ivp(system.rhs, (t_eval[0], t_eval[-1]), y0, method=method, t_eval=t_eval,
                    rtol=rtol, atol=atol)
    elapsed = time.perf_counter() - tic
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    spring = next(f for f in system.forces if isinstance(f, HingeSpringDamper))
    theta, rate, pv, vv, en = [], [], [], [], []
    for y in sol.y.T:
        k = system.kin(y)
        theta.append(spring.angle(k))
        rate.append(spring.rate(k))
        a, b = system.violation(y)
        pv.append(a)
        vv.append(b)
        en.append(system.energy(y))
    return ArmReference(t=sol.t, theta=np.array(theta), theta_dot=np.array(rate),
                        position_violation=np.array(pv), velocity_violation=np.array(vv),
                        energy=np.array(en), y=sol.y, system=system, nfev=system.nfev,
                        wall_time_s=elapsed)
