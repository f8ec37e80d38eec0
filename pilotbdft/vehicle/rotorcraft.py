"""A small parametric hover roll-lateral rotorcraft: rigid-body roll with a first-order
flapping (disc-tilt) lag, seat position relative to the roll axis, control gearing.

States x = [v (m/s), p (rad/s), phi (rad), b (rad, lateral disc tilt)] (+ an actuator state
when tau_actuator > 0), body axes (x forward, y right, z down); input delta = lateral cyclic:

    v' = Y_v v + Y_phi phi + Y_b b
    p' = L_v v + L_b b
    phi' = p
    b' = -b / tau_f - p + (B_lat / tau_f) delta

with L_b = -L_p / tau_f, B_lat = L_delta / L_b, Y_b = Y_delta / B_lat, so that the
quasi-steady limit (tau_f -> 0) gives back p' = L_p p + L_v v + L_delta delta and the
side-force derivative Y_delta. Positive delta (stick right) rolls right (p > 0).

Output: the SPECIFIC FORCE at the pilot (what an accelerometer fixed there reads),
f = a - g, in the pilot model's airframe axes. Derivation (linear, hover, roll axis through
the CG, pilot point r = (0, y_s, -h) in body axes, i.e. h above and y_s right of the CG):

* inertial acceleration of the point, body axes: a = a_G + w' x r (w x (w x r) is second
  order), with a_G,y = v' (no r U - p W terms in hover) and w' x r = (-h q', h p', y_s p');
* gravity in body axes: g_y = g cos(theta) sin(phi) ~ Y_phi phi (Y_phi is g cos theta_trim),
  g_z = g cos(phi) cos(theta) = g + O(phi^2);
* lateral (+right): f_y = v' - Y_phi phi + h p' = Y_v v + Y_b b + h p'. The g phi term that
  v' carries (the bank tilts gravity into the body y axis) cancels: in a steady bank the
  pilot feels no side force, because gravity pulls on seat and arm alike;
* vertical (+up in the pilot model, = -z body): f_up = -(a_z - g_z) - g = -y_s p' to first
  order (the trim 1 g is in the pilot model's own gravity).

The pilot model applies f uniformly to every arm segment: the roll acceleration's gradient
along the arm (the Euler force -m p' x r varies with each segment's height, ~0.15 m between
shoulder and arm COM) and the rotational d'Alembert torques are neglected; `h` is taken at
the pilot model's reference point (the thorax frame origin, near shoulder height).

Gearing: delta [deg of cyclic] = stick_gearing [deg/in] x grip_length [in/rad] x theta [rad]
(theta = stick angle, small-angle grip displacement grip_length x theta). Optional: a
first-order actuator lag and a pure delay (Pade).
"""
from __future__ import annotations

import control
import numpy as np

__all__ = ["PARAMETERS", "rotorcraft_roll", "gearing_deg_per_rad"]

INCH = 0.0254  # m

# name: (unit as it must be written in the data file, default or None if required)
PARAMETERS = {
    "Y_v": ("1/s", None), "Y_phi": ("m/s^2", None), "L_v": ("rad/(s*m)", None),
    "L_p": ("1/s", None), "L_delta": ("rad/s^2/deg", None), "Y_delta": ("m/s^2/deg", None),
    "tau_flap": ("s", None), "seat_height": ("m", None), "seat_lateral": ("m", 0.0),
    "grip_length": ("m", None), "stick_gearing": ("deg/in", None),
    "tau_actuator": ("s", 0.0), "delay": ("s", 0.0), "pade_order": ("1", 3),
}


def gearing_deg_per_rad(stick_gearing, grip_length) -> float:
    """Degrees of lateral cyclic per radian of stick angle."""
    return float(stick_gearing) * float(grip_length) / INCH


def rotorcraft_roll(Y_v, Y_phi, L_v, L_p, L_delta, Y_delta, tau_flap, seat_height,
                    grip_length, stick_gearing, seat_lateral=0.0, tau_actuator=0.0,
                    delay=0.0, pade_order=3) -> control.StateSpace:
    """Stick angle (rad) -> specific force at the pilot (m/s^2), see the module docstring.
    Outputs `specific_force_lateral` (+right) and `specific_force_vertical` (+up); states
    `v`, `p`, `phi`, `b` (+ `actuator`, + `delay*`)."""
    if tau_flap <= 0:
        raise ValueError(f"tau_flap must be > 0 s, got {tau_flap}")
    L_b = -L_p / tau_flap
    B_lat = L_delta / L_b
    Y_b = Y_delta / B_lat
    A = np.array([[Y_v, 0.0, Y_phi, Y_b],
                  [L_v, 0.0, 0.0, L_b],
                  [0.0, 1.0, 0.0, 0.0],
                  [0.0, -1.0, 0.0, -1.0 / tau_flap]])
    B = np.array([[0.0], [0.0], [0.0], [B_lat / tau_flap]])
    pdot = A[1]
    vdot_minus_g = A[0] - np.array([0.0, 0.0, Y_phi, 0.0])
    C = np.vstack([vdot_minus_g + seat_height * pdot, -seat_lateral * pdot])
    rigid = control.ss(A, B, C, np.zeros((2, 1)), states=["v", "p", "phi", "b"],
                       inputs=["cyclic"], outputs=["specific_force_lateral",
                                                   "specific_force_vertical"])
    G = gearing_deg_per_rad(stick_gearing, grip_length)
    front = control.ss([], [], [], [[G]], inputs=["stick_angle"], outputs=["u"])
    if tau_actuator > 0:
        front = control.ss([[-1 / tau_actuator]], [[G / tau_actuator]], [[1.0]], [[0.0]],
                           states=["actuator"], inputs=["stick_angle"], outputs=["u"])
    if delay > 0:
        num, den = control.pade(float(delay), int(pade_order))
        d = control.ss(control.tf(num, den))
        d = control.ss(d.A, d.B, d.C, d.D, states=[f"delay{i}" for i in range(d.nstates)],
                       inputs=["u"], outputs=["u"])
        front = _series(front, d, "stick_angle")
    return _series(front, rigid, "stick_angle")


def _series(first, second, in_name):
    """first -> second as one StateSpace, keeping the state names."""
    s = control.series(first, second)
    return control.ss(s.A, s.B, s.C, s.D, states=list(first.state_labels) + list(second.state_labels)
                      if first.nstates + second.nstates == s.nstates else None,
                      inputs=[in_name], outputs=list(second.output_labels))
