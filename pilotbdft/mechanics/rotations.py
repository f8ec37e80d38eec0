"""Quaternion and rotation helpers that work on CasADi expressions and on numbers.

Quaternions are (w, x, y, z), Hamilton product. R(q) maps body to reference frame."""
from __future__ import annotations

import casadi as ca
import numpy as np


def skew(v):
    """[v]x, the cross-product matrix: skew(a) b = a x b."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]),
                      ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def quat_mul(a, b):
    """Hamilton product a (x) b of quaternions (w, x, y, z)."""
    aw, av = a[0], a[1:4]
    bw, bv = b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def quat_to_matrix(q):
    """Rotation matrix of a (not necessarily unit) quaternion; normalised inside, so a
    small drift of |q| does not distort the rotation."""
    q = q / ca.norm_2(q)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_rate_body(q, w_body):
    """dq/dt for angular velocity in the body (moving) frame: q' = q (x) (0, w) / 2."""
    return 0.5 * quat_mul(q, ca.vertcat(0, w_body))


def quat_rate_matrix_left(q):
    """E(q) with dq/dt = E(q) w / 2 for w in the reference frame: q' = (0, w) (x) q / 2."""
    w, v = q[0], q[1:4]
    return ca.vertcat(-v.T, w * ca.SX.eye(3) - skew(v))


def axis_angle_matrix(axis, angle):
    """Rotation about a unit axis (numbers or CasADi), Rodrigues' formula."""
    a = ca.DM(axis) if not isinstance(axis, (ca.SX, ca.MX)) else axis
    K = skew(a)
    return ca.SX.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


# ---------------------------------------------------------------- numeric versions


def np_matrix_to_quat(Rm) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    Rm = np.asarray(Rm, float)
    tr = np.trace(Rm)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (Rm[2, 1] - Rm[1, 2]) / s, (Rm[0, 2] - Rm[2, 0]) / s, (Rm[1, 0] - Rm[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(Rm)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + Rm[i, i] - Rm[j, j] - Rm[k, k])
        q = np.zeros(4)
        q[0] = (Rm[k, j] - Rm[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (Rm[j, i] + Rm[i, j]) / s
        q[1 + k] = (Rm[k, i] + Rm[i, k]) / s
    q = np.asarray(q, float)
    return q if q[0] >= 0 else -q


def np_quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion (normalised inside), as a NumPy array: the formula
    of `quat_to_matrix` in NumPy (a CasADi round trip costs ~0.4 ms a call)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def np_rotvec_matrix(rv) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle, rad)."""
    rv = np.asarray(rv, float)
    th = np.linalg.norm(rv)
    if th < 1e-15:
        return np.eye(3)
    a = rv / th   # Rodrigues' formula, as `axis_angle_matrix`, in NumPy
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)
