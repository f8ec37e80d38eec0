"""The muscles of an MJCF export: one spatial tendon per muscle (origin and insertion sites,
the same straight line as ours) driven by MuJoCo's own `muscle` actuator.

What is the same: the line of action, hence every tendon length and moment arm (a test
compares MuJoCo's tendon lengths and Jacobians with `pilot.kinematics`), the peak isometric
force f0 and the normalising length (MuJoCo's L0 = our l_norm with no tendon, LT = 0).

What differs, and why it cannot be the same model:
* The force law. MuJoCo's muscle has its own piecewise-quadratic force-length curve (peak at
  1, zero outside `lmin`-`lmax`), force-velocity curve (`vmax`, `fvmax`) and passive curve
  (`fpmax` at `lmax`); ours is eqs. (38)-(40) (f1 peaks at 0.95, f3 = 1.3 atan(0.1
  (x - 0.22)^10)). MuJoCo's default curve parameters are kept: the export carries the
  geometry and strength, not the chapter's law.
* The reflex. Our activation is a = clip(a0 + kp x + kv v) inside the equations; MuJoCo takes
  activations as open-loop controls, so the export holds a constant a0 (keyframe "a0") and
  kp = kv = 0. A reflex must be closed by the user's controller.
* Activation dynamics: MuJoCo's muscle always has first-order activation dynamics
  (`timeconst` 10 ms up, 40 ms down, as our optional ones); our default has none.
"""
from __future__ import annotations

from xml.etree import ElementTree as ET

import numpy as np

__all__ = ["add_muscles", "site_body", "MUSCLE_RANGE"]

# MuJoCo's operating range of normalised length (its default): lengthrange = range * l_norm
MUSCLE_RANGE = (0.75, 1.05)


def _vec(v):
    return " ".join(f"{float(x):.10g}" for x in np.ravel(v))


def site_body(frame: str) -> str:
    """The MJCF body that carries a point given in our `frame` (the hand rides on the stick,
    in MJCF on `wrist_link`, so that its tendons span the wrist hinges)."""
    return {"airframe": "world", "stick": "wrist_link"}.get(frame, frame)


def _site_pos(params, frame, point):
    """A point in our body frame, in the frame of the MJCF body that carries it."""
    point = np.asarray(point, float)
    if frame == "stick":   # wrist_link's origin is the wrist point, axes the stick's at rest
        return point - np.asarray(params.joints["wrist"].position_in_child, float)
    return point


def add_muscles(root: ET.Element, bodies: dict, params, a0=0.05) -> list:
    """Add a site pair, a spatial tendon and a muscle actuator for every enabled muscle;
    `bodies`: MJCF body name -> element ("world" the worldbody); `a0` one activation for all
    or one per muscle, stored as keyframe "a0". Returns the muscle labels in actuator order."""
    from pilotbdft.pilot.kinematics import muscle_geometry_at_reference
    muscles = params.enabled_muscles
    a0 = np.broadcast_to(np.asarray(a0, float), (len(muscles),))
    lengths = {g.label: g.length for g in muscle_geometry_at_reference(params)}
    tendons, actuators = ET.SubElement(root, "tendon"), ET.SubElement(root, "actuator")
    for m in muscles:
        for end, frame, point in (("o", m.origin_body, m.origin), ("i", m.insertion_body, m.insertion)):
            ET.SubElement(bodies[site_body(frame)], "site", name=f"{m.label}_{end}",
                          pos=_vec(_site_pos(params, frame, point)), size="0.004")
        sp = ET.SubElement(tendons, "spatial", name=m.label)
        ET.SubElement(sp, "site", site=f"{m.label}_o")
        ET.SubElement(sp, "site", site=f"{m.label}_i")
        l_norm = lengths[m.label]   # the "reference" normalisation: x = 1 at the reference posture
        ET.SubElement(actuators, "muscle", name=m.label, tendon=m.label, force=f"{m.f0:.10g}",
                      range=_vec(MUSCLE_RANGE), lengthrange=_vec(np.multiply(MUSCLE_RANGE, l_norm)))
    ET.SubElement(ET.SubElement(root, "keyframe"), "key", name="a0", ctrl=_vec(a0), act=_vec(a0))
    return [m.label for m in muscles]
