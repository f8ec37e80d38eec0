"""Import a MoBL-ARMS-style OpenSim model (``.osim`` XML, OpenSim 4 format) as pilot data.

The XML is parsed directly (the ``opensim`` package is not needed). The model is posed at
its reference configuration: every independent coordinate = 0 and every coupled coordinate
from its CoordinateCouplerConstraint (all MoBL body frames are then parallel to the thorax).
Bodies are grouped by the kinematic tree into the pilot's frames:

* ``airframe``: the thorax and everything proximal of the humerus (clavicle, scapula and
  phantom bodies: the shoulder girdle is frozen; their masses are dropped),
* ``humerus``: the humerus; ``forearm``: ulna + radius merged in the ulna frame,
* ``hand``: every body distal of the wrist (proximal row, hand), merged and lumped into the
  stick by the pilot reader, its points given in the forearm frame.

Bodies lighter than ``PHANTOM_MASS`` (MoBL's 0.1 g phantom bodies) are dropped. Joint
centres are the frame origins at q = 0 (glenohumeral centre, elbow centre, radiocarpal
centre). Each muscle head of the template (by default the bundled pilot, whose Table-4
grouping maps MoBL names to the chapter's muscles) takes the model's max isometric force,
optimal fibre length, tendon slack length, pennation and its path's end points (origin =
the end on the more proximal group), active at q = 0, moved into the frame of its group.
Posture, stick, joint stiffness/damping and alpha joints come from the template.

Dropped, and listed in the report (``meta.opensim_import`` of the data): wrap objects, via
points, the other muscles, girdle and phantom bodies, coordinate limit forces and
ligaments, the Millard curve shapes and activation constants. The report also lists the
quantities filled in from the template, and its short text (`io.opensim_report`, also
``meta.opensim_import.summary``) is printed when a model is loaded; as part of the data's
meta it travels into every export of the model (JSON, scaled TOML, MJCF comment).
"""
from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pilotbdft.io.opensim_report import import_report, unchanged_quantities
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE, PilotDataError, PilotParams, load_pilot_data

__all__ = ["PHANTOM_MASS", "ANCHORS", "OsimModel", "read_osim", "reference_poses",
           "opensim_data", "load_opensim"]

PHANTOM_MASS = 1e-3   # kg; MoBL's massless helper bodies weigh 1e-4 kg
# first body of each group in the kinematic tree -> pilot group
ANCHORS = {"humerus": "humerus", "ulna": "forearm", "proximal_row": "hand"}
GROUP_ORDER = ("airframe", "humerus", "forearm", "hand")
_GROUP_BODY = {"airframe": "airframe", "humerus": "humerus", "forearm": "forearm", "hand": "stick"}
_POINT_FRAME = {"airframe": "airframe", "humerus": "humerus", "forearm": "forearm", "hand": "forearm"}


# ----------------------------------------------------------------------------- parsing
@dataclass
class OsimModel:
    """What the importer reads from an .osim file (SI units, as OpenSim stores them)."""
    name: str
    gravity: np.ndarray
    bodies: dict                      # name -> (mass, com, inertia 3x3 about com)
    joints: dict                      # child body -> dict(name, parent, X_pf, X_cf, axes)
    coupler: dict                     # dependent coordinate -> (independent, function)
    muscles: dict                     # name -> dict(f0, l0, ls, pennation, points, wraps)
    other_forces: list = field(default_factory=list)


def _vec(text, n=3) -> np.ndarray:
    v = np.array([float(s) for s in (text or "").split()], float)
    if v.size != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return v


def _euler_xyz(a) -> np.ndarray:
    """Body-fixed X-Y-Z Euler angles (OpenSim frame orientation) -> rotation matrix."""
    return _axis_rot([1, 0, 0], a[0]) @ _axis_rot([0, 1, 0], a[1]) @ _axis_rot([0, 0, 1], a[2])


def _axis_rot(axis, angle) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _function(el):
    """An OpenSim Function element -> a Python callable of one coordinate value."""
    kind = el.tag
    if kind == "Constant":
        c = float(el.findtext("value"))
        return lambda q: c
    if kind == "MultiplierFunction":   # what OpenSim's scale tool wraps functions in
        inner, scale = _function(el.find("function")[0]), float(el.findtext("scale"))
        return lambda q: scale * inner(q)
    if kind == "LinearFunction":
        a, b = _vec(el.findtext("coefficients"), 2)
        return lambda q: a * q + b
    x = np.array(el.findtext("x").split(), float)
    y = np.array(el.findtext("y").split(), float)
    if kind == "PiecewiseLinearFunction" or (kind == "SimmSpline" and x.size == 2):
        return lambda q: float(np.interp(q, x, y))
    if kind in ("SimmSpline", "NaturalCubicSpline"):
        from scipy.interpolate import CubicSpline
        spline = CubicSpline(x, y, bc_type="natural")
        return lambda q: float(spline(q))
    raise ValueError(f"unsupported OpenSim function {kind}")


def _first_function(el):
    kids = [c for c in el if c.tag not in ("coordinates", "axis")]
    return _function(kids[0])


def _body_name(path: str) -> str:
    """'/bodyset/humerus' or '../humerus' or 'humerus' -> 'humerus'; ground -> 'ground'."""
    return path.strip().rstrip("/").split("/")[-1]


def read_osim(path) -> OsimModel:
    """Parse bodies, joints, coordinate couplers and muscles of an OpenSim 4 model file."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise PilotDataError(str(path), f"not valid OpenSim XML: {exc}") from None
    model = root.find("Model")
    if model is None or model.find("BodySet") is None:
        raise PilotDataError(str(path), "no <Model> with a <BodySet> (not an OpenSim 4 model)")
    bodies = {}
    for b in model.find("BodySet").iter("Body"):
        I6 = _vec(b.findtext("inertia"), 6)
        xx, yy, zz, xy, xz, yz = I6
        bodies[b.get("name")] = (float(b.findtext("mass")), _vec(b.findtext("mass_center")),
                                 np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    joints = {}
    for j in model.find("JointSet").find("objects"):
        frames = {f.get("name"): f for f in j.find("frames")}
        pf, cf = frames[j.findtext("socket_parent_frame")], frames[j.findtext("socket_child_frame")]
        offset = lambda f: (_euler_xyz(_vec(f.findtext("orientation"))), _vec(f.findtext("translation")))
        axes = []
        st = j.find("SpatialTransform")
        for ta in (st if st is not None else []):
            axes.append((ta.get("name"), (ta.findtext("coordinates") or "").split(),
                         _vec(ta.findtext("axis")), _first_function(ta)))
        joints[_body_name(cf.findtext("socket_parent"))] = dict(
            name=j.get("name"), kind=j.tag, parent=_body_name(pf.findtext("socket_parent")),
            X_pf=offset(pf), X_cf=offset(cf), axes=axes)
    coupler = {}
    for c in model.iter("CoordinateCouplerConstraint"):
        coupler[c.findtext("dependent_coordinate_name").strip()] = (
            c.findtext("independent_coordinate_names").split(),
            _function(c.find("coupled_coordinates_function")[0]),
            float(c.findtext("scale_factor") or 1.0))
    muscles, other = {}, []
    for f in model.find("ForceSet").find("objects"):
        if f.find("max_isometric_force") is None or f.find("GeometryPath") is None:
            other.append(f"{f.tag} {f.get('name')}")
            continue
        muscles[f.get("name")] = _read_muscle(f)
    return OsimModel(model.get("name") or path.stem, _vec(model.findtext("gravity")), bodies,
                     joints, coupler, muscles, other)


def _read_muscle(f) -> dict:
    gp = f.find("GeometryPath")
    points = []
    for p in gp.find("PathPointSet").find("objects"):
        pt = dict(name=p.get("name"), kind=p.tag, body=_body_name(p.findtext("socket_parent_frame")))
        if p.tag == "MovingPathPoint":
            pt["moving"] = [(_body_name(p.findtext(f"socket_{a}_coordinate")),
                             _function(p.find(f"{a}_location")[0])) for a in "xyz"]
        else:
            pt["location"] = _vec(p.findtext("location"))
        if p.tag == "ConditionalPathPoint":
            pt["coordinate"] = _body_name(p.findtext("socket_coordinate"))
            pt["range"] = _vec(p.findtext("range"), 2)
        points.append(pt)
    wraps = [w.findtext("wrap_object").strip() for w in gp.iter("PathWrap")]
    return dict(f0=float(f.findtext("max_isometric_force")), l0=float(f.findtext("optimal_fiber_length")),
                ls=float(f.findtext("tendon_slack_length")),
                pennation=float(f.findtext("pennation_angle_at_optimal") or 0.0),
                points=points, wraps=wraps, kind=f.tag)


# ---------------------------------------------------------------------------- kinematics
def _coordinates(m: OsimModel) -> dict:
    """Coordinate values of the reference configuration: independent 0, coupled f(0)."""
    q = {c: 0.0 for j in m.joints.values() for _, cs, _, _ in j["axes"] for c in cs}
    for dep, (ind, fn, scale) in m.coupler.items():
        q[dep] = scale * fn(*(q.get(i, 0.0) for i in ind))
    return q


def reference_poses(m: OsimModel, q: dict | None = None) -> dict:
    """Body -> (R, p): rotation and origin in the thorax-rooted ground at coordinates q.
    A CustomJoint's rotations apply in order about their axes (body-fixed sequence),
    translations along their axes in the parent offset frame."""
    q = _coordinates(m) if q is None else q
    poses = {"ground": (np.eye(3), np.zeros(3))}

    def pose(body):
        if body not in poses:
            j = m.joints[body]
            Rp, pp = pose(j["parent"])
            Rpf, tpf = j["X_pf"]
            R, t = np.eye(3), np.zeros(3)
            for name, cs, axis, fn in j["axes"]:
                value = fn(q[cs[0]]) if cs else fn(0.0)
                if name.startswith("rotation"):
                    R = R @ _axis_rot(axis, value)
                else:
                    t = t + value * axis / np.linalg.norm(axis)
            Rcf, tcf = j["X_cf"]
            R_f = Rp @ Rpf
            p_f = pp + Rp @ tpf
            R_m, p_m = R_f @ R, p_f + R_f @ t
            R_b = R_m @ Rcf.T
            poses[body] = (R_b, p_m - R_b @ tcf)
        return poses[body]
    for b in m.bodies:
        pose(b)
    return poses


# ----------------------------------------------------------------------------- reduction
class _Reduced:
    """The model at its reference configuration, seen in the pilot's frames (all parallel
    to the thorax there; origins at the anchor bodies' origins)."""

    def __init__(self, m: OsimModel):
        self.m, self.q = m, _coordinates(m)
        poses = reference_poses(m, self.q)
        root = next(b for b, j in m.joints.items() if j["parent"] == "ground")
        R0, p0 = poses[root]
        self.pose = {b: (R0.T @ R, R0.T @ (p - p0)) for b, (R, p) in poses.items() if b != "ground"}
        self.group = {b: self._group_of(b) for b in m.bodies}
        missing = [a for a in ANCHORS if a not in m.bodies]
        if missing:
            raise PilotDataError(m.name, f"not a MoBL-ARMS-style model: no body {missing} "
                                         f"(expected {', '.join(ANCHORS)})")
        anchor = {g: b for b, g in ANCHORS.items()}
        self.origin = {"airframe": np.zeros(3), **{g: self.pose[b][1] for g, b in anchor.items()}}

    def _group_of(self, body):
        while body in self.m.joints:
            if body in ANCHORS:
                return ANCHORS[body]
            body = self.m.joints[body]["parent"]
        return "airframe"

    def point(self, body, local) -> tuple[str, np.ndarray]:
        """(group, coordinates in the group's point frame) of a body-fixed point."""
        R, p = self.pose[body]
        g = self.group[body]
        return g, R @ local + p - self.origin[_POINT_FRAME[g]]

    def mass_properties(self, group):
        """(mass, COM, inertia about COM) of a group's non-phantom bodies, group frame
        (the hand in the forearm frame), and the bodies merged."""
        ref = self.origin["forearm" if group == "hand" else group]
        parts, names = [], []
        for b, (mass, com, I) in self.m.bodies.items():
            if self.group[b] == group and mass >= PHANTOM_MASS:
                R, p = self.pose[b]
                parts.append((mass, R @ com + p - ref, R @ I @ R.T))
                names.append(b)
        m = sum(x[0] for x in parts)
        c = sum(x[0] * x[1] for x in parts) / m
        J = sum(x[2] + x[0] * ((x[1] - c) @ (x[1] - c) * np.eye(3) - np.outer(x[1] - c, x[1] - c))
                for x in parts)
        return m, c, 0.5 * (J + J.T), names

    def active_points(self, muscle):
        out, inactive = [], []
        for pt in muscle["points"]:
            if pt["kind"] == "ConditionalPathPoint":
                lo, hi = pt["range"]
                if not lo <= self.q[pt["coordinate"]] <= hi:
                    inactive.append(pt["name"])
                    continue
            loc = (np.array([fn(self.q[c]) for c, fn in pt["moving"]]) if "moving" in pt
                   else pt["location"])
            out.append((pt["name"], *self.point(pt["body"], loc)))
        return out, inactive


def _q(value, unit, source, **extra):
    v = value.tolist() if isinstance(value, np.ndarray) else float(value)
    return {"value": v, "unit": unit, "source": source, **extra}


def _inertia6(J):
    return np.array([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]])


def opensim_data(path, template=None) -> dict:
    """Pilot input data (the TOML file's structure) from an OpenSim model, with the
    non-anatomical data from ``template`` (a TOML path; default: the bundled pilot). The
    import report is ``data['meta']['opensim_import']``."""
    path = Path(path)
    m = read_osim(path)
    red = _Reduced(m)
    with open(template or DEFAULT_PILOT_FILE, "rb") as fh:
        data = tomllib.load(fh)
    sid = f"S{1 + max([int(k[1:]) for k in data['sources'] if k[1:].isdigit()] or [0])}"
    data["sources"][sid] = (f"OpenSim model '{m.name}' ({path.name}), read by pilotbdft.io.opensim "
                            "at the reference configuration (independent coordinates 0)")
    src = lambda what: f"{sid} {what}"
    data["gravity"] = _q(m.gravity, "m/s^2", src("gravity"))
    report = _report_base(m, path, red)
    for group, key in (("humerus", ("bodies", "humerus")), ("forearm", ("bodies", "forearm")),
                       ("hand", ("hand",))):
        mass, com, J, names = red.mass_properties(group)
        node = data
        for k in key:
            node = node[k]
        what = " + ".join(names) + (", in the forearm frame" if group == "hand" else "")
        node["mass"] = _q(mass, "kg", src(f"[derived] mass of {what}"))
        node["com_in_forearm" if group == "hand" else "com"] = _q(com, "m", src(f"[derived] COM of {what}"))
        node["inertia"] = _q(_inertia6(J), "kg*m^2", src(f"[derived] inertia about the COM of {what}"),
                             order="xx yy zz xy xz yz")
        report["kept"]["bodies"][group] = names
    centre = {g: red.origin[g] for g in ("humerus", "forearm", "hand")}
    joints = data["joints"]
    joints["shoulder"]["position_in_parent"] = _q(centre["humerus"], "m", src("[derived] glenohumeral centre (humerus origin) in the thorax frame"))
    joints["elbow"]["position_in_parent"] = _q(centre["forearm"] - centre["humerus"], "m", src("[derived] elbow centre (ulna origin) in the humerus frame"))
    joints["wrist"]["position_in_parent"] = _q(centre["hand"] - centre["forearm"], "m", src("[derived] radiocarpal centre (proximal_row origin) in the ulna frame"))
    for name in ("shoulder", "elbow"):
        joints[name]["position_in_child"] = _q(np.zeros(3), "m", src(f"{name} child frame origin = joint centre"))
    _fill_muscles(data["muscles"], m, red, src, report)
    template_name = Path(template or DEFAULT_PILOT_FILE).name
    with open(template or DEFAULT_PILOT_FILE, "rb") as fh:
        report["filled_from_template"] = {"file": template_name,
                                          "quantities": unchanged_quantities(data, tomllib.load(fh))}
    report["summary"] = import_report(report)
    data.setdefault("meta", {})
    data["meta"].update(name=f"opensim:{m.name}", description=(
        f"Anatomy from the OpenSim model '{m.name}' ({path.name}); posture, stick, joint "
        f"stiffness/damping and alpha joints from {Path(template or DEFAULT_PILOT_FILE).name}."),
        opensim_import=report)
    return data


def _report_base(m, path, red) -> dict:
    dropped_bodies = {b: mass for b, (mass, _, _) in m.bodies.items()
                      if red.group[b] == "airframe" and mass >= PHANTOM_MASS}
    phantoms = [b for b, (mass, _, _) in m.bodies.items() if 0 < mass < PHANTOM_MASS]
    return {"file": path.name, "model": m.name,
            "configuration": "independent coordinates 0, coupled ones from their couplers",
            "kept": {"bodies": {}, "muscles": {}},
            "dropped": {"bodies_frozen_into_airframe_kg": dropped_bodies,
                        "phantom_bodies": phantoms, "muscles": [], "wrap_objects": {},
                        "via_points": {}, "inactive_conditional_points": {},
                        "other_forces": m.other_forces,
                        "muscle_model": "the Millard2012 curves, activation constants and "
                                        "max_contraction_velocity (pilotbdft uses the chapter's "
                                        "Hill law)"}}


def _fill_muscles(items, m, red, src, report):
    used = set()
    for mus in items:
        wraps = False
        for head in mus["heads"]:
            name = head["mobl_name"]
            if name not in m.muscles:
                raise PilotDataError(f"{red.m.name}: muscles[{mus['label']}]", f"no muscle "
                                     f"{name!r} in the OpenSim model")
            om = m.muscles[name]
            used.add(name)
            pts, inactive = red.active_points(om)
            (n0, g0, p0), (n1, g1, p1) = pts[0], pts[-1]
            if GROUP_ORDER.index(g0) > GROUP_ORDER.index(g1):
                (n0, g0, p0), (n1, g1, p1) = (n1, g1, p1), (n0, g0, p0)
            want = (mus["origin_body"], mus["insertion_body"])
            if (_GROUP_BODY[g0], _GROUP_BODY[g1]) != want:
                raise PilotDataError(f"{red.m.name}: {name}", f"path spans {g0} -> {g1} but the "
                                     f"template's muscle {mus['label']} joins {want[0]} -> {want[1]}")
            head["f0"] = _q(om["f0"], "N", src(f"{name} max_isometric_force"))
            head["l0"] = _q(om["l0"], "m", src(f"{name} optimal_fiber_length"))
            head["tendon_slack"] = _q(om["ls"], "m", src(f"{name} tendon_slack_length"))
            head["pennation"] = _q(om["pennation"], "rad", src(f"{name} pennation_angle_at_optimal"))
            head["origin"] = _q(p0, "m", src(f"[derived] {n0} at the reference configuration"), frame=_POINT_FRAME[g0])
            head["insertion"] = _q(p1, "m", src(f"[derived] {n1} at the reference configuration"), frame=_POINT_FRAME[g1])
            wraps |= bool(om["wraps"])
            d = report["dropped"]
            if om["wraps"]:
                d["wrap_objects"][name] = om["wraps"]
            if len(pts) > 2:
                d["via_points"][name] = len(pts) - 2
            if inactive:
                d["inactive_conditional_points"][name] = inactive
            report["kept"]["muscles"][name] = mus["label"]
        mus["wraps_in_mobl"] = wraps
    report["dropped"]["muscles"] = sorted(set(m.muscles) - used)


_ANNOUNCED: set = set()


def _announce(path: Path, text: str, stream=None) -> None:
    """Print the report on stderr, once per file (and contents) in this process."""
    import sys
    key = (str(path.resolve()), path.stat().st_mtime_ns, path.stat().st_size)
    if key in _ANNOUNCED:
        return
    _ANNOUNCED.add(key)
    print("pilotbdft: " + text, file=stream or sys.stderr)


def load_opensim(path, template=None, overrides=None, quiet=False) -> PilotParams:
    """Pilot parameters from an OpenSim model file (see ``opensim_data``); the import
    report (`import_report`) is printed on stderr once per file unless ``quiet``."""
    try:
        data = opensim_data(path, template)
    except (KeyError, ValueError, TypeError, AttributeError) as exc:
        if isinstance(exc, PilotDataError):
            raise
        raise PilotDataError(str(path), f"cannot import this OpenSim model ({type(exc).__name__}: {exc})") from None
    params = load_pilot_data(data, path, overrides)
    if not quiet:
        _announce(Path(path), data["meta"]["opensim_import"]["summary"])
    return params
