"""Spatial rigid bodies and joints built from bond-graph elements."""
from pilotbdft.mechanics.bodies import Ground, Hinge, HingedBody, MassProperties, RigidBody
from pilotbdft.mechanics.joints import (JointSpring, SoftConstraint, rotational_spring,
                                        spherical_joint)
from pilotbdft.mechanics.rotations import (axis_angle_matrix, np_matrix_to_quat, np_quat_to_matrix,
                                           np_rotvec_matrix, quat_mul, quat_to_matrix, skew)

__all__ = ["Ground", "Hinge", "HingedBody", "MassProperties", "RigidBody", "JointSpring",
           "SoftConstraint", "rotational_spring", "spherical_joint",
           "axis_angle_matrix", "np_matrix_to_quat", "np_quat_to_matrix", "np_rotvec_matrix",
           "quat_mul", "quat_to_matrix", "skew"]
