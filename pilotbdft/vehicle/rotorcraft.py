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

from dataclasses import dataclass, fields

import control
import numpy as np

__all__ = ["PARAMETERS", "ControlLag", "PilotStation", "RollDerivatives", "StickGearing",
           "rotorcraft_roll", "rotorcraft_roll_from_parameters", "gearing_deg_per_rad"]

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


@dataclass(frozen=True)
class RollDerivatives:
    """Stability and control derivatives of the hover roll-lateral model, and its flap lag.

    Parameters
    ----------
    Y_v : float
        Side-force derivative on lateral speed (1/s).
    Y_phi : float
        Gravity in the bank, g cos(theta_trim) (m/s^2).
    L_v : float
        Roll moment derivative on lateral speed (rad/(s m)).
    L_p : float
        Quasi-steady roll damping (1/s).
    L_delta : float
        Quasi-steady roll control derivative (rad/s^2/deg).
    Y_delta : float
        Side-force control derivative (m/s^2/deg).
    tau_flap : float
        Flapping (disc-tilt) time constant (s), > 0.

    Examples
    --------
    >>> d = RollDerivatives(-0.038, 9.77, -0.31, -11.6, 2.75, 0.166, 0.072)
    >>> round(d.L_p / d.tau_flap, 1)
    -161.1
    """
    Y_v: float
    Y_phi: float
    L_v: float
    L_p: float
    L_delta: float
    Y_delta: float
    tau_flap: float


@dataclass(frozen=True)
class PilotStation:
    """Where the pilot sits relative to the roll axis (through the CG).

    Parameters
    ----------
    seat_height : float
        Height of the pilot model's reference point above the roll axis (m).
    seat_lateral : float
        Lateral offset to the right of the roll axis (m).

    Examples
    --------
    >>> PilotStation(0.5).seat_lateral
    0.0
    """
    seat_height: float
    seat_lateral: float = 0.0


@dataclass(frozen=True)
class StickGearing:
    """Stick angle -> lateral cyclic: delta [deg] = stick_gearing x grip_length [in/rad] x theta.

    Parameters
    ----------
    grip_length : float
        Pivot-to-grip length (m).
    stick_gearing : float
        Cyclic per grip displacement (deg/in).

    Examples
    --------
    >>> round(StickGearing(0.5, 1.5902).deg_per_rad(), 3)
    31.303
    """
    grip_length: float
    stick_gearing: float

    def deg_per_rad(self) -> float:
        """Degrees of lateral cyclic per radian of stick angle.

        Returns
        -------
        float
            `gearing_deg_per_rad(stick_gearing, grip_length)`.

        Examples
        --------
        >>> StickGearing(0.0254, 2.0).deg_per_rad()
        2.0
        """
        return gearing_deg_per_rad(self.stick_gearing, self.grip_length)


@dataclass(frozen=True)
class ControlLag:
    """What lies between the stick and the rotor: a first-order actuator and a pure delay.

    Parameters
    ----------
    tau_actuator : float
        Actuator time constant (s); 0: none.
    delay : float
        Pure delay (s), as a Pade approximant; 0: none.
    pade_order : int
        Order of the Pade approximant.

    Examples
    --------
    >>> ControlLag(delay=0.05).pade_order
    3
    """
    tau_actuator: float = 0.0
    delay: float = 0.0
    pade_order: int = 3


def rotorcraft_roll(derivatives: RollDerivatives, station: PilotStation, gearing: StickGearing,
                    lag: ControlLag | None = None) -> control.StateSpace:
    """Stick angle (rad) -> specific force at the pilot (m/s^2), see the module docstring.

    Parameters
    ----------
    derivatives : RollDerivatives
        The roll-lateral derivatives and flap lag.
    station : PilotStation
        The pilot's position relative to the roll axis.
    gearing : StickGearing
        Stick angle -> lateral cyclic.
    lag : ControlLag, optional
        Actuator lag and delay (default: none).

    Returns
    -------
    control.StateSpace
        Input `stick_angle`; outputs `specific_force_lateral` (+right) and
        `specific_force_vertical` (+up); states `v`, `p`, `phi`, `b` (+ `actuator`,
        + `delay*`).

    Examples
    --------
    >>> sys = rotorcraft_roll(RollDerivatives(-0.038, 9.77, -0.31, -11.6, 2.75, 0.166, 0.072),
    ...                       PilotStation(0.5), StickGearing(0.5, 1.5902))
    >>> sys.nstates, list(sys.output_labels)[0]
    (4, 'specific_force_lateral')
    """
    rigid = _roll_flap(derivatives, station)
    return _series(_control_path(gearing.deg_per_rad(), lag or ControlLag()), rigid, "stick_angle")


def rotorcraft_roll_from_parameters(values: dict) -> control.StateSpace:
    """`rotorcraft_roll` from plain values named as in PARAMETERS.

    Parameters
    ----------
    values : dict
        Every required name of PARAMETERS (optional ones take their defaults).

    Returns
    -------
    control.StateSpace
        As `rotorcraft_roll`.

    Examples
    --------
    >>> v = dict(Y_v=-0.038, Y_phi=9.77, L_v=-0.31, L_p=-11.6, L_delta=2.75, Y_delta=0.166,
    ...          tau_flap=0.072, seat_height=0.5, grip_length=0.5, stick_gearing=1.5902)
    >>> rotorcraft_roll_from_parameters(v).nstates
    4
    """
    def pick(cls):
        return cls(**{f.name: values[f.name] for f in fields(cls) if f.name in values})
    return rotorcraft_roll(pick(RollDerivatives), pick(PilotStation), pick(StickGearing),
                           pick(ControlLag))


def _roll_flap(d: RollDerivatives, station: PilotStation) -> control.StateSpace:
    """The rigid-body roll with flap lag: cyclic (deg) -> specific force at the pilot."""
    if d.tau_flap <= 0:
        raise ValueError(f"tau_flap must be > 0 s, got {d.tau_flap}")
    L_b = -d.L_p / d.tau_flap
    B_lat = d.L_delta / L_b
    Y_b = d.Y_delta / B_lat
    A = np.array([[d.Y_v, 0.0, d.Y_phi, Y_b],
                  [d.L_v, 0.0, 0.0, L_b],
                  [0.0, 1.0, 0.0, 0.0],
                  [0.0, -1.0, 0.0, -1.0 / d.tau_flap]])
    B = np.array([[0.0], [0.0], [0.0], [B_lat / d.tau_flap]])
    pdot = A[1]
    vdot_minus_g = A[0] - np.array([0.0, 0.0, d.Y_phi, 0.0])
    C = np.vstack([vdot_minus_g + station.seat_height * pdot, -station.seat_lateral * pdot])
    return control.ss(A, B, C, np.zeros((2, 1)), states=["v", "p", "phi", "b"],
                      inputs=["cyclic"], outputs=["specific_force_lateral",
                                                  "specific_force_vertical"])


def _control_path(G, lag: ControlLag) -> control.StateSpace:
    """Stick angle -> cyclic: gearing G (deg/rad), then the actuator lag and the delay."""
    front = control.ss([], [], [], [[G]], inputs=["stick_angle"], outputs=["u"])
    if lag.tau_actuator > 0:
        front = control.ss([[-1 / lag.tau_actuator]], [[G / lag.tau_actuator]], [[1.0]], [[0.0]],
                           states=["actuator"], inputs=["stick_angle"], outputs=["u"])
    if lag.delay > 0:
        num, den = control.pade(float(lag.delay), int(lag.pade_order))
        d = control.ss(control.tf(num, den))
        d = control.ss(d.A, d.B, d.C, d.D, states=[f"delay{i}" for i in range(d.nstates)],
                       inputs=["u"], outputs=["u"])
        front = _series(front, d, "stick_angle")
    return front


def _series(first, second, in_name):
    """first -> second as one StateSpace, keeping the state names."""
    s = control.series(first, second)
    return control.ss(s.A, s.B, s.C, s.D, states=list(first.state_labels) + list(second.state_labels)
                      if first.nstates + second.nstates == s.nstates else None,
                      inputs=[in_name], outputs=list(second.output_labels))
