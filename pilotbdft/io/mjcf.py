"""MJCF export of the passive arm + stick, and MuJoCo's forced response as an anchor.

The same bodies (mass, COM, inertia about the COM), joint centres, spring and damping
values, stick hinge and gravity as `pilot.assembly.build_pilot_model(muscles=False)`, written
for MuJoCo. Where the two formalisms differ, and what that does:

* Spherical joints (`joints="hinges"`, the default: plain MJCF, no code) are three hinges
  in series (x, y, z of the parent body's frame at rest, the frame our spring uses), each
  with its own stiffness and damping. Our spring acts on
  the rotation vector of the relative quaternion (V = 2 v^T K v); three hinges put
  (1/2) sum k_i phi_i^2 on Euler angles. The two agree to first order in the rotation
  (second-order differences of ~phi^2, i.e. ~1e-4 at 0.01 rad). `joints="ball"` writes
  ball joints and our law is applied by `io.mjcf_passive` as a passive force (exact).
* The closed loop. Ours: an exact hinge for the stick's rotation, and a pivot translation
  held by a stiff spring + damper (singular perturbation, k = `pivot_stiffness`). MuJoCo's:
  the stick hinged exactly to the world (its pivot is not softened), and the arm's last link
  (`wrist_link`, carrying `link_share` of the stick's mass and inertia about the same COM)
  welded to the stick by a soft equality constraint (time constant `weld_timeconst`,
  default two time steps). Rigidly welded, the split of the inertia changes nothing; the
  weld's softness adds constraint modes near 1 / (2 pi weld_timeconst) Hz instead of our
  pivot modes at 273-343 Hz, and, as MuJoCo's impedance is at most d = 0.9999, a
  residual compliance ~ (1 - d) tc^2 / m of the welded pair: the gain moves by 1.5e-5 at
  tc = 1 ms, link_share 0.1 (measured; `io.mjcf_passive.anchor_mjcf` for the anchor's).
* Airframe acceleration a(t): ours, d'Alembert forces -m a on every body; MuJoCo's, the
  same forces as `xfrc_applied` at each body's COM (an open-loop control of `rollout`).
* Muscles (`muscles=True`; `io.mjcf_muscles`): a spatial tendon per muscle on the same
  line of action, driven by MuJoCo's own muscle actuator at a constant a0. Its force law
  differs and the reflex loop a = clip(a0 + kp x) cannot be written as an actuator, so this
  is interchange of geometry and strength, not the same model; the passive anchor
  (`muscles=False`, the default) is the like-for-like comparison. `muscles="callback"`
  writes the tendons without actuators for our law and reflex (`io.mjcf_hill`): the
  muscled like-for-like comparison.
* Integration: MuJoCo steps with a fixed step (`implicitfast`: joint damping implicit);
  our reference is CVODES or harmonic balance. Its error shrinks with the step.

* Axes: ours (the airframe's: x forward, y up, z right, gravity -y) by default; `z_up=True`
  puts everything in a static body "airframe" rotated by `Z_UP` (+90 deg about x), MuJoCo's
  z-up convention. Joint coordinates are relative, so only world-frame quantities rotate
  (gravity, the d'Alembert forces: `airframe_rotation`).

`with_pilot=False` writes the bare stick (one hinge body), which MuJoCo represents exactly.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

__all__ = ["MjcfOptions", "to_mjcf", "write_mjcf", "airframe_rotation", "STICK_JOINT", "Z_UP"]

STICK_JOINT = "stick"
# the z-up export's rotation, airframe -> world (x forward, y left, z up): +90 deg about x
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
AIRFRAME_BODY = "airframe"


def _vec(v):
    return " ".join(f"{float(x):.10g}" for x in np.ravel(v))


def _quat(R):
    from pilotbdft.mechanics.rotations import np_matrix_to_quat
    q = np_matrix_to_quat(np.asarray(R, float))
    return _vec(q if q[0] >= 0 else -q)


def _inertial(parent, mass, com, J):
    J = np.asarray(J, float)
    ET.SubElement(parent, "inertial", pos=_vec(com), mass=f"{float(mass):.10g}",
                  fullinertia=_vec([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]))


def _hinges(body, name, pos, axes, stiffness, damping, joint_type="hinges"):
    """Three hinges at `pos` (child frame) about the columns of `axes` (child frame); or
    (`joints="ball"`) one ball joint without MJCF spring or damping, carrying our diagonal
    stiffness and damping (parent axes at rest) as its `user` data (`io.mjcf_passive`)."""
    if joint_type == "ball":
        ET.SubElement(body, "joint", name=name, type="ball", pos=_vec(pos), stiffness="0",
                      damping="0", user=_vec([*stiffness, *damping]))
        return
    for i, tag in enumerate("xyz"):
        ET.SubElement(body, "joint", name=f"{name}_{tag}", type="hinge", pos=_vec(pos),
                      axis=_vec(axes[:, i]), stiffness=f"{float(stiffness[i]):.10g}",
                      damping=f"{float(damping[i]):.10g}", springref="0")


@dataclass(frozen=True)
class MjcfOptions:
    """What `to_mjcf` writes: the model's choices and MuJoCo's settings.

    Parameters
    ----------
    with_pilot : bool
        The arm + stick (False: the bare stick).
    timestep : float
        MuJoCo's step (s).
    integrator : str
        MuJoCo's integrator ("implicitfast", "RK4", ...).
    weld_timeconst : float or None
        Time constant of the grip weld (s); None: two time steps.
    link_share : float
        Share of the stick's mass and inertia carried by the arm's `wrist_link`.
    alpha : float
        Scales stiffness and damping of `params.alpha_joints`, as the model does.
    gravity : bool
        False switches gravity off (as `build_pilot_model(gravity=False)`).
    muscles : bool or str
        True or "mujoco": every enabled muscle as a tendon + MuJoCo muscle at activation
        `a0`; "callback": the tendons only, for our law and reflex as a passive callback
        (`io.mjcf_hill.HillTendons`, with `joints="ball"`); False: none.
    a0 : float
        The muscles' constant activation.
    joints : str
        "hinges": three hinges per spherical joint, each with its MJCF spring and damper
        (plain MuJoCo); "ball": ball joints whose spring-damper `io.mjcf_passive` applies
        (the like-for-like anchor).
    z_up : bool
        MuJoCo's convention, z up: the whole model inside a static body "airframe" rotated
        by `Z_UP` (+90 deg about x: world x = our x forward, y = -our z (left), z = our y
        (up)); gravity along -z. False: our axes (y up), the world frame is the airframe's.

    Examples
    --------
    >>> MjcfOptions(joints="ball").checked().joints
    'ball'
    """
    with_pilot: bool = True
    timestep: float = 5e-4
    integrator: str = "implicitfast"
    weld_timeconst: float | None = None
    link_share: float = 0.1
    alpha: float = 1.0
    gravity: bool = True
    muscles: bool | str = False
    a0: float = 0.05
    joints: str = "hinges"
    z_up: bool = False

    def checked(self) -> "MjcfOptions":
        """The options, validated.

        Returns
        -------
        MjcfOptions
            The same options (ValueError naming a bad one).

        Examples
        --------
        >>> MjcfOptions().checked().timestep
        0.0005
        """
        if self.joints not in ("hinges", "ball"):
            raise ValueError(f"joints must be 'hinges' or 'ball', got {self.joints!r}")
        if self.muscles not in (False, True, "mujoco", "callback"):
            raise ValueError(f"muscles must be True, False, 'mujoco' or 'callback', got {self.muscles!r}")
        return self


def to_mjcf(params=None, options: MjcfOptions | None = None, **changes) -> str:
    """The passive arm + stick (or the bare stick) as an MJCF document.

    Parameters
    ----------
    params : PilotParams, optional
        The pilot's data (default `pilot.params.load_pilot()`).
    options : MjcfOptions, optional
        What to write (default MjcfOptions()).
    **changes
        MjcfOptions fields on top of `options`, e.g. ``joints="ball"``.

    Returns
    -------
    str
        The MJCF document.

    Examples
    --------
    >>> xml = to_mjcf(with_pilot=False)
    >>> xml.startswith('<mujoco model="bare_stick">')
    True
    """
    o = dataclasses.replace(options or MjcfOptions(), **changes).checked()
    from pilotbdft.pilot.params import load_pilot
    p = params if params is not None else load_pilot()
    st, post = p.stick, p.posture
    name = ({"callback": "pilot_tendons"}.get(o.muscles, "pilot_muscled") if o.muscles
            else "pilot_passive") if o.with_pilot else "bare_stick"
    root = ET.Element("mujoco", model=name)
    root.append(ET.Comment(_header(o)))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    if o.with_pilot and o.joints == "ball":
        ET.SubElement(root, "size", nuser_jnt="6")
    rot = Z_UP if o.z_up else np.eye(3)
    opt = ET.SubElement(root, "option", timestep=f"{o.timestep:.10g}", integrator=o.integrator,
                        gravity=_vec(rot @ np.asarray(p.gravity if o.gravity else np.zeros(3), float)))
    world = ET.SubElement(root, "worldbody")
    if o.z_up:     # a static body (no joint, no mass) whose frame is the airframe's
        world = ET.SubElement(world, "body", name=AIRFRAME_BODY, quat=_quat(Z_UP))
    share = float(o.link_share) if o.with_pilot else 0.0
    if o.with_pilot:
        sb = p.bodies["stick"]
        mass, com, J = sb.mass, np.asarray(sb.com, float), np.asarray(sb.inertia, float)
    else:
        mass = st.lever_mass + st.grip_mass
        com, J = np.asarray(st.lever_com, float), np.asarray(st.lever_inertia, float)
    stick = ET.SubElement(world, "body", name="stick", pos=_vec(st.pivot), quat=_quat(post.pose("stick")[0]))
    ET.SubElement(stick, "joint", name=STICK_JOINT, type="hinge", pos="0 0 0", axis=_vec(st.axis),
                  stiffness=f"{st.spring:.10g}", damping=f"{st.damping:.10g}", springref="0")
    _inertial(stick, (1 - share) * mass, com, (1 - share) * J)
    if o.with_pilot:
        bodies = _add_arm(world, p, o.alpha, share, mass, com, J, o.joints)
        _add_capsules({**bodies, "stick": stick}, p)
        _add_weld(root, opt, o)
        if o.muscles:
            from pilotbdft.io.mjcf_muscles import add_muscles
            add_muscles(root, {"world": world, **bodies}, p, o.a0, actuators=o.muscles != "callback")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


# m: radius of the segments' capsules, drawn only (assumption: a forearm-like 3 cm; the
# capsules take no part in contact or inertia, which the <inertial> elements state)
CAPSULE_RADIUS = 0.03


def _header(o: MjcfOptions) -> str:
    """Units, conventions, provenance and the keyframe rule, for a reader of the file."""
    from pilotbdft import __version__
    lines = [f" Written by pilotbdft {__version__} (io.mjcf.to_mjcf), from the pilot data file's",
             " bodies, joints and stick. Units SI: m, kg, s, rad, N, N m/rad.",
             *([" Axes: z up (MuJoCo's convention). Everything sits in the static body",
                " '" + AIRFRAME_BODY + "', whose frame is the airframe's (x forward, y up, z right),",
                " rotated +90 deg about x: world x = airframe x (forward), world y = -airframe z",
                " (left), world z = airframe y (up); quat 0.7071068 0.7071068 0 0. Gravity -z."]
               if o.z_up else [" Axes: the airframe's, x forward, y up, z right; gravity along -y."]),
             " Stick hinge '" + STICK_JOINT + "': positive = grip to the right.",
             " Capsules are drawn only (contype = conaffinity = 0); <inertial> gives the masses."]
    if o.muscles == "callback":
        lines += [" Muscles: one spatial tendon each, no actuator; tendon user = (f0 N, l_norm m,",
                  " vmax m/s). Our Hill law and reflex act through a passive callback",
                  " (pilotbdft.io.mjcf_hill.HillTendons); without it the tendons carry no force."]
    elif o.muscles:
        lines += [" Muscles: one spatial tendon + MuJoCo muscle each, activation held at a0.",
                  " Keyframe 'a0' holds those activations: apply it (mj_resetDataKeyframe(m, d, 0))",
                  " and keep ctrl at its values (rollout: put mjSTATE_CTRL in the control spec),",
                  " or the muscles are off."]
    return "\n" + "\n".join(lines) + "\n"


def _add_capsules(bodies, p):
    """A capsule along each segment, joint to joint in the body's frame (for viewers)."""
    j = p.joints
    ends = {"humerus": (j["shoulder"].position_in_child, j["elbow"].position_in_parent),
            "forearm": (j["elbow"].position_in_child, j["wrist"].position_in_parent),
            "stick": (np.zeros(3), j["wrist"].position_in_child)}
    for name, (a, b) in ends.items():
        ET.SubElement(bodies[name], "geom", name=f"{name}_capsule", type="capsule",
                      fromto=_vec(np.concatenate([a, b])), size=f"{CAPSULE_RADIUS:g}",
                      contype="0", conaffinity="0", group="1")


def _add_weld(root, opt, o: MjcfOptions):
    """The soft weld of the arm's last link to the stick (the loop closure)."""
    weld = ET.SubElement(ET.SubElement(root, "equality"), "weld", name="grip",
                         body1="wrist_link", body2="stick")
    tc = 2 * o.timestep if o.weld_timeconst is None else float(o.weld_timeconst)
    weld.set("solref", f"{tc:.10g} 1")
    if tc < 2 * o.timestep:   # MuJoCo would silently raise it to 2 steps
        ET.SubElement(opt, "flag", refsafe="disable")
    weld.set("solimp", "0.9999 0.9999 0.001 0.5 2")


def _add_arm(world, p, alpha, share, stick_mass, stick_com, stick_J, joint_type):
    post, joints = p.posture, p.joints
    scale = {n: (alpha if n in p.alpha_joints else 1.0) for n in joints}
    R = {n: post.pose(n)[0] for n in ("humerus", "forearm", "stick")}
    R["airframe"] = np.eye(3)
    parent_el, parent, bodies = world, "airframe", {}
    for name, jname in (("humerus", "shoulder"), ("forearm", "elbow")):
        j, b = joints[jname], p.bodies[name]
        Rp, Rc = R[j.parent], R[name]
        origin = post.pose(name)[1]
        pos = origin if parent == "airframe" else post.from_airframe(parent, origin)
        el = ET.SubElement(parent_el, "body", name=name, pos=_vec(pos), quat=_quat(Rp.T @ Rc))
        _hinges(el, jname, j.position_in_child, Rc.T @ Rp, scale[jname] * j.stiffness,
                scale[jname] * j.damping, joint_type)
        _inertial(el, b.mass, b.com, b.inertia)
        parent_el, parent, bodies[name] = el, name, el
    j = joints["wrist"]                       # forearm -> wrist_link, frame = stick at rest
    Rf, Rs = R["forearm"], R["stick"]
    link = ET.SubElement(parent_el, "body", name="wrist_link", pos=_vec(j.position_in_parent),
                         quat=_quat(Rf.T @ Rs))
    _hinges(link, "wrist", [0, 0, 0], Rs.T @ Rf, scale["wrist"] * j.stiffness,
            scale["wrist"] * j.damping, joint_type)
    # the link's frame origin is the wrist point, at position_in_child of the stick frame
    _inertial(link, share * stick_mass, np.asarray(stick_com) - np.asarray(j.position_in_child),
              share * np.asarray(stick_J))
    return {**bodies, "wrist_link": link}


def airframe_rotation(model) -> np.ndarray:
    """The rotation from our airframe axes to the model's world axes: `Z_UP` for a z-up
    export (the static body "airframe"), else the identity.

    Parameters
    ----------
    model : mujoco.MjModel
        An exported model.

    Returns
    -------
    ndarray
        3 x 3 rotation matrix (world = R airframe).

    Examples
    --------
    >>> import mujoco
    >>> m = mujoco.MjModel.from_xml_string(to_mjcf(with_pilot=False, z_up=True))
    >>> bool(np.allclose(airframe_rotation(m), Z_UP))
    True
    """
    import mujoco
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, AIRFRAME_BODY)
    if body < 0:
        return np.eye(3)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, model.body_quat[body])
    return R.reshape(3, 3)


def write_mjcf(path, params=None, **options) -> Path:
    """Write `to_mjcf(params, **options)` to `path` (atomic rename); returns the path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(to_mjcf(params, **options))
    tmp.replace(path)
    return path
