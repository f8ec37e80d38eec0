"""The muscles of an MJCF export: one spatial tendon per muscle (origin and insertion sites,
the same straight line as ours) driven by MuJoCo's own `muscle` actuator
(`to_mjcf(muscles=True)`), or by our law as a passive callback (`muscles="callback"`: no
actuator, no keyframe; `io.mjcf_hill.HillTendons` applies the chapter's law and reflex).
Either way each tendon's `user` data are (f0 N, l_norm m, vmax m/s), l_norm the reference
normalisation (the length at the reference posture, our default).

The rest of this docstring is about the MuJoCo muscle actuator.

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


def _user_size(root: ET.Element):
    """Declare the tendons' 3 user numbers (a <size> before the model's sections)."""
    size = root.find("size")
    if size is None:
        size = ET.Element("size")
        root.insert(next(i for i, el in enumerate(root) if el.tag == "option"), size)
    size.set("nuser_tendon", "3")


def add_muscles(root: ET.Element, bodies: dict, params, a0=0.05, actuators=True) -> list:
    """Add a site pair and a spatial tendon (user data f0, l_norm, vmax) for every enabled
    muscle, and (`actuators`) a MuJoCo muscle actuator on it.

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The <mujoco> element (its <option> already written).
    bodies : dict
        MJCF body name -> element ("world" the worldbody).
    params : PilotParams
        The pilot.
    a0 : float or array_like
        One activation for all or one per muscle, stored as keyframe "a0" (actuators only).
    actuators : bool
        False: tendons only, for `io.mjcf_hill.HillTendons`.

    Returns
    -------
    list
        The muscle labels in tendon (and actuator) order.

    Examples
    --------
    >>> from pilotbdft.io.mjcf import to_mjcf
    >>> "<muscle " in to_mjcf(muscles="callback")
    False
    """
    from pilotbdft.physiology.hill import VMAX
    from pilotbdft.pilot.kinematics import muscle_geometry_at_reference
    muscles = params.enabled_muscles
    a0 = np.broadcast_to(np.asarray(a0, float), (len(muscles),))
    lengths = {g.label: g.length for g in muscle_geometry_at_reference(params)}
    _user_size(root)
    tendons = ET.SubElement(root, "tendon")
    acts = ET.SubElement(root, "actuator") if actuators else None
    for m in muscles:
        for end, frame, point in (("o", m.origin_body, m.origin), ("i", m.insertion_body, m.insertion)):
            ET.SubElement(bodies[site_body(frame)], "site", name=f"{m.label}_{end}",
                          pos=_vec(_site_pos(params, frame, point)), size="0.004")
        l_norm = lengths[m.label]   # the "reference" normalisation: x = 1 at the reference posture
        user = " ".join(f"{float(v):.17g}" for v in (m.f0, l_norm, VMAX))   # our law's numbers, exact
        sp = ET.SubElement(tendons, "spatial", name=m.label, user=user)
        ET.SubElement(sp, "site", site=f"{m.label}_o")
        ET.SubElement(sp, "site", site=f"{m.label}_i")
        if acts is None:
            continue
        ET.SubElement(acts, "muscle", name=m.label, tendon=m.label, force=f"{m.f0:.10g}",
                      range=_vec(MUSCLE_RANGE), lengthrange=_vec(np.multiply(MUSCLE_RANGE, l_norm)))
    if acts is not None:
        ET.SubElement(ET.SubElement(root, "keyframe"), "key", name="a0", ctrl=_vec(a0), act=_vec(a0))
    return [m.label for m in muscles]
