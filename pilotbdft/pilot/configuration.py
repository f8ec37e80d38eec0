"""The pilot model's state as a function of its configuration, and its static equilibrium.

The arm + stick has 7 degrees of freedom: the attitudes of humerus and forearm and the
stick angle; the stick's translation follows the wrist (the pivot spring takes up the
difference). At rest every other state follows from them: momenta are zero, body
positions, joint-spring rotations (from the reference posture) and muscle vectors
(eq. 52) are geometry, and the pivot spring holds the gap between the stick's pivot
point and the pivot. `state_map` writes this as a CasADi function x(z, p) of the
configuration z = (vector part of the humerus and forearm attitude quaternions, stick
angle) and of the model's parameters (so symbolic data-file quantities carry through);
`analysis.equilibrium.static_equilibrium` solves f(x(z, p), p) = 0 for z.

Working on this manifold removes what makes the full state's equilibrium non-unique:
the integrated geometric states (muscle vectors, joint rotations, positions, quaternion
norms) carry conserved offsets; here they are exactly consistent, as in the initial pose
the simulations start from. The implicit function theorem then gives dz/dp from the
7 x 7 force balance.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.mechanics.rotations import axis_angle_matrix, quat_to_matrix

__all__ = ["CONFIG_SIZE", "state_map", "configuration_of"]

CONFIG_SIZE = 7


def _quat_of_near_identity(M):
    """Unit quaternion (w > 0) of a rotation matrix near the identity (smooth there)."""
    w = 0.5 * ca.sqrt(1 + M[0, 0] + M[1, 1] + M[2, 2])
    return ca.vertcat(w, (M[2, 1] - M[1, 2]) / (4 * w), (M[0, 2] - M[2, 0]) / (4 * w),
                      (M[1, 0] - M[0, 1]) / (4 * w))


def _col(v):
    return ca.reshape(ca.SX(v), 3, 1)


def _frames(pm, z):
    """(R, origin) of every frame at configuration z, and the stick pivot point's gap."""
    q, p = pm.quantities, pm.params
    j = {n: (lambda a, n=n: q(f"joints.{n}.{a}", getattr(p.joints[n], a))) for n in p.joints}
    att = {}
    for k, name in enumerate(("humerus", "forearm")):
        v = z[3 * k:3 * k + 3]
        att[name] = ca.vertcat(ca.sqrt(1 - ca.dot(v, v)), v)
    R_h, R_f = quat_to_matrix(att["humerus"]), quat_to_matrix(att["forearm"])
    R_s = axis_angle_matrix(np.asarray(p.stick.axis, float), z[6])
    o_h = _col(j["shoulder"]("position_in_parent")) - ca.mtimes(R_h, _col(j["shoulder"]("position_in_child")))
    elbow = o_h + ca.mtimes(R_h, _col(j["elbow"]("position_in_parent")))
    o_f = elbow - ca.mtimes(R_f, _col(j["elbow"]("position_in_child")))
    wrist = o_f + ca.mtimes(R_f, _col(j["wrist"]("position_in_parent")))
    grip = _col(q("stick.grip_in_stick", p.stick.grip_in_stick))
    o_s = wrist - ca.mtimes(R_s, grip)
    frames = {"airframe": (ca.SX.eye(3), ca.SX.zeros(3, 1)), "humerus": (R_h, o_h),
              "forearm": (R_f, o_f), "stick": (R_s, o_s)}
    return frames, att, o_s - _col(q("stick.pivot", p.stick.pivot))


def _rest(pm, frame):
    return ca.SX.eye(3) if frame in ("airframe", "stick") else ca.SX(pm.quantities.reference_pose(frame)[0])


def state_map(pm) -> ca.Function:
    """x(z, p): the state at rest at configuration z (see module doc), p the model's
    parameter vector. Only the pilot model without activation dynamics."""
    if not pm.with_pilot or not pm.soft_pivot or pm.options.activation_dynamics:
        raise ValueError("state_map needs the pilot model with the soft pivot and no "
                         "activation dynamics")
    eq = pm.equations()
    z = ca.SX.sym("z", CONFIG_SIZE)
    frames, att, gap = _frames(pm, z)
    val = {}
    for name in ("humerus", "forearm"):
        body = pm.bodies[name]
        R, o = frames[name]
        val[body.att.name] = att[name]
        val[body.pos.name] = o + ca.mtimes(R, _col(body._com))
    stick = pm.bodies["stick"]
    R_s, o_s = frames["stick"]
    val[stick.spring.name] = z[6]
    val[stick.pos.name] = o_s + ca.mtimes(R_s, _col(stick._com))
    val[pm.pivot_C.name] = -gap   # the pivot C integrates v_airframe - v_stick pivot point
    for name, spring in pm.joint_springs.items():
        jt = pm.params.joints[name]
        Rp, Rc = frames[jt.parent][0], frames[jt.child][0]
        rest = ca.mtimes(_rest(pm, jt.parent).T, _rest(pm, jt.child))
        val[spring.name] = _quat_of_near_identity(ca.mtimes([Rp.T, Rc, rest.T]))
    for mu in pm.muscles:
        spec, key = mu["muscle"], f"muscles.{mu['label']}"
        Ra, oa = frames[spec.origin_body]
        Rb, ob = frames[spec.insertion_body]
        a = oa + ca.mtimes(Ra, _col(pm.quantities(f"{key}.origin", spec.origin)))
        b = ob + ca.mtimes(Rb, _col(pm.quantities(f"{key}.insertion", spec.insertion)))
        val[mu["PE"].name] = b - a
    parts = []
    for name in eq.state_names:
        n = eq.state_slices[name].stop - eq.state_slices[name].start
        parts.append(ca.reshape(val[name], n, 1) if name in val else ca.SX.zeros(n, 1))
    return ca.Function("state_of_configuration", [z, eq.p], [ca.vertcat(*parts)], ["z", "p"], ["x"])


def configuration_of(pm, x) -> np.ndarray:
    """z of a state vector (attitude quaternions with w >= 0, stick angle)."""
    eq, x = pm.equations(), np.asarray(x, float)
    out = []
    for name in ("humerus", "forearm"):
        qv = x[eq.state_slices[pm.bodies[name].att.name]]
        qv = qv / np.linalg.norm(qv) * np.sign(qv[0] or 1.0)
        out.extend(qv[1:])
    out.append(x[eq.state_slices[pm.stick_state]][0])
    return np.array(out)
