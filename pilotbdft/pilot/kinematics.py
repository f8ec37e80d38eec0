"""Reference-posture kinematics and mass properties of the pilot data (pure numpy).

Elementary rotations (built on mechanics' rotation-vector helper), parallel-axis sums,
the inertia check, the bare lever's mass properties, lever + hand, and the muscle lines
at the reference posture.
"""
from __future__ import annotations

import numpy as np

from pilotbdft.mechanics.rotations import np_rotvec_matrix
from pilotbdft.pilot.schema import (FRAMES, Body, MuscleGeometry, PilotDataError, PilotParams,
                                    Posture, Stick, _frozen)

__all__ = ["rotation_x", "rotation_y", "rotation_z", "combine_masses", "check_inertia",
           "lever_inertia", "stick_body", "arm_joint_centres", "muscle_geometry_at_reference", "moment_arms"]


def rotation_x(a: float) -> np.ndarray:
    """Rotation by angle a [rad] about x."""
    return np_rotvec_matrix([a, 0.0, 0.0])


def rotation_y(a: float) -> np.ndarray:
    """Rotation by angle a [rad] about y."""
    return np_rotvec_matrix([0.0, a, 0.0])


def rotation_z(a: float) -> np.ndarray:
    """Rotation by angle a [rad] about z."""
    return np_rotvec_matrix([0.0, 0.0, a])


def _shift_inertia(mass: float, d: np.ndarray) -> np.ndarray:
    """Parallel-axis term: inertia of a point mass at offset d from the reference point."""
    return mass * (d @ d * np.eye(3) - np.outer(d, d))


def combine_masses(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Merge (mass, com, inertia about com) parts expressed in one frame."""
    m = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / m
    inertia = sum(p[2] + _shift_inertia(p[0], p[1] - com) for p in parts)
    return m, com, inertia


def check_inertia(inertia: np.ndarray, key: str) -> np.ndarray:
    """Symmetric, positive definite, principal moments obeying the triangle inequality."""
    scale = max(float(np.abs(inertia).max()), 1e-300)
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-9 * scale):
        raise PilotDataError(key, "inertia matrix is not symmetric")
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if eig[0] <= 0:
        raise PilotDataError(key, f"inertia is not positive definite (principal moments {eig})")
    if eig[2] > eig[0] + eig[1] + 1e-9 * scale:
        raise PilotDataError(key, f"principal moments {eig} violate the triangle inequality "
                                  "(largest > sum of the other two)")
    return inertia



def lever_inertia(L: float, m_l: float, r: float, m_g: float):
    """Thin-walled tube along +y from the pivot plus a point mass at the grip.

    Returns COM, inertia about the COM (stick frame) and inertia about the hinge (x)."""
    tube_I = m_l * np.diag([L**2 / 12 + r**2 / 2, r**2, L**2 / 12 + r**2 / 2])
    parts = [(m_l, np.array([0.0, L / 2, 0.0]), tube_I)]
    if m_g > 0:
        parts.append((m_g, np.array([0.0, L, 0.0]), np.zeros((3, 3))))
    m, com, inertia = combine_masses(parts)
    i_axis = inertia[0, 0] + m * (com[1] ** 2 + com[2] ** 2)
    return com, inertia, float(i_axis)


def stick_body(stick: Stick, hand: dict, posture: Posture) -> Body:
    """Lever + hand. The hand frame = forearm frame (neutral wrist), so rotate by R_f."""
    R_f = posture.R_forearm
    hand_com = posture.from_airframe("stick", posture.to_airframe("forearm", hand["com_in_forearm"]))
    hand_I = R_f @ hand["inertia"] @ R_f.T  # stick frame = airframe orientation
    lever = (stick.lever_mass + stick.grip_mass, np.asarray(stick.lever_com), np.asarray(stick.lever_inertia))
    m, com, inertia = combine_masses([lever, (hand["mass"], hand_com, hand_I)])
    inertia = check_inertia(0.5 * (inertia + inertia.T), "bodies.stick.inertia")
    return Body(name="stick", mass=m, com=_frozen(com), inertia=_frozen(inertia),
                frame="stick (origin pivot, airframe axes when centred); lever + lumped hand")




def arm_joint_centres(angles: dict, j: dict):
    """Body rotations and joint centres (airframe) of the reference posture from its angles:
    returns R_humerus, R_forearm, shoulder, humerus origin, elbow, forearm origin, wrist."""
    R_h = (rotation_x(angles["shoulder_adduction"]) @ rotation_z(angles["shoulder_flexion"])
           @ rotation_y(angles["humeral_internal_rotation"]))
    R_f = R_h @ rotation_z(angles["elbow_flexion"])
    shoulder = j["shoulder"]["position_in_parent"]
    o_h = shoulder - R_h @ j["shoulder"]["position_in_child"]
    elbow = o_h + R_h @ j["elbow"]["position_in_parent"]
    o_f = elbow - R_f @ j["elbow"]["position_in_child"]
    wrist = o_f + R_f @ j["wrist"]["position_in_parent"]
    return R_h, R_f, shoulder, o_h, elbow, o_f, wrist


def muscle_geometry_at_reference(params: PilotParams, include_disabled: bool = False) -> list:
    """Per muscle: origin and insertion in the airframe at the reference posture and the
    straight-line length l_ref (the normalising length for which x = l / l_ref = 1)."""
    out = []
    for m in params.muscles:
        if not (m.enabled or include_disabled):
            continue
        o = params.posture.to_airframe(m.origin_body, m.origin)
        i = params.posture.to_airframe(m.insertion_body, m.insertion)
        out.append(MuscleGeometry(number=m.number, label=m.label, origin=_frozen(o),
                                  insertion=_frozen(i), length=float(np.linalg.norm(i - o)),
                                  l0_plus_slack=m.l0 + m.tendon_slack))
    return out


def moment_arms(params: PilotParams, muscle) -> dict:
    """|r x u| [m] of a muscle's straight line about each joint centre it spans, at the
    reference posture: {joint name: moment arm}."""
    post = params.posture
    a = post.to_airframe(muscle.origin_body, muscle.origin)
    b = post.to_airframe(muscle.insertion_body, muscle.insertion)
    u = (b - a) / np.linalg.norm(b - a)
    centres = {"shoulder": post.shoulder, "elbow": post.elbow, "wrist": post.wrist}
    i0, i1 = FRAMES.index(muscle.origin_body), FRAMES.index(muscle.insertion_body)
    return {j: float(np.linalg.norm(np.cross(centres[j] - a, u)))
            for j in list(centres)[min(i0, i1):max(i0, i1)]}
