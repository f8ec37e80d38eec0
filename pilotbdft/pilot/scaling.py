"""Anthropometric scaling: a pilot data file for a given stature, body mass and sex.

Ratio scaling of the default pilot, as OpenSim's Scale Tool scales a generic model: the
default data (MoBL-ARMS 4.1) keep their shape (3-D centres of mass, products of inertia,
attachment points) and de Leva's (1996) Table 4 proportions give the change with stature,
mass and sex (values cross-checked across codings in pilot-anthropometry.md section 3.1;
the biobuddy (1 - x) CoM coding and the female-hand typos of section 3.3 are avoided):

* segment length: the default length times k = L / L_default, L = de Leva mean length
  (sex) * stature / reference stature (sex) for the subject and the default subject; or
  k = measured joint-centre length / the file's;
* segment mass: the default mass times (mass fraction (sex) * body mass) / (male fraction *
  default body mass): a ratio, so the scaled pilot keeps MoBL's split of the arm's mass
  (0.93, 1.04 and 1.20 times de Leva's for upper arm, forearm and hand);
* CoM moved with the segment (k) and along its axis by the change of de Leva's CoM fraction;
* inertia about the CoM: I' = (m'/m) k^2 R I R, R = diag(radius-of-gyration ratio),
  longitudinal ratio on the body's y axis (the long axis of the MoBL humerus and ulna);
* attachment points move with their segment (humerus points with k_upper_arm about the GH
  centre, forearm points with k_forearm about the elbow, hand points with k_hand about the
  wrist, thorax/scapula points with stature about the GH centre);
* l0 and tendon slack scale with the straight musculotendon length in the reference posture
  (OpenSim Scale Tool, pilot-anthropometry.md 4.1);
* f0 scales with (mass / mass_default)^(2/3) (PredSim scaleMuscleForce.m, section 4.2a) or,
  with ``strength_law="volume"``, with total muscle volume / fibre length (Handsfield 2014
  regression as used with Rajagopal 2016, section 4.2b; a lower-limb regression).

The cockpit stays fixed: shoulder (GH) centre, stick pivot and grip. The posture is
re-solved so the wrist reaches the grip: the elbow flexion from the GH-grip distance (the
root nearest the default), then the smallest rotation of the humerus from its default
orientation; a pilot whose arm cannot reach the grip raises ``UnreachableGrip``.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pilotbdft.pilot.params import (DEFAULT_PILOT_FILE, POSTURE_ANGLES, PilotDataError, input_data,
                                    PilotParams, load_pilot_data, rotation_x, rotation_y,
                                    rotation_z)
from pilotbdft.pilot.units import KIND, unit_factor

__all__ = ["DE_LEVA", "DE_LEVA_REFERENCE", "STRENGTH_LAWS", "Subject", "SegmentProperties",
           "ScaledPilot", "UnreachableGrip", "de_leva_segment", "default_subject",
           "scale_pilot", "write_pilot", "base_document"]

SEXES = ("m", "f")
STRENGTH_LAWS = ("mass^(2/3)", "volume")
# de Leva (1996) J Biomech 29:1223, Table 4, via pilot-anthropometry.md 3.1 (BMClab/BMC,
# coxswain and Visual3D agree): mean length [m], mass fraction, CoM fraction from the
# proximal joint, radii of gyration (sagittal, transverse, longitudinal) / length.
DE_LEVA = {
    "upper_arm": {"m": (0.2817, 0.0271, 0.5772, (0.285, 0.269, 0.158)),   # SJC -> EJC
                  "f": (0.2751, 0.0255, 0.5754, (0.278, 0.260, 0.148))},
    "forearm": {"m": (0.2689, 0.0162, 0.4574, (0.276, 0.265, 0.121)),     # EJC -> WJC
                "f": (0.2643, 0.0138, 0.4559, (0.261, 0.257, 0.094))},
    "hand": {"m": (0.0862, 0.0061, 0.7900, (0.628, 0.513, 0.401)),        # WJC -> MET3
             "f": (0.0780, 0.0056, 0.7474, (0.531, 0.454, 0.335))},
}
DE_LEVA_REFERENCE = {"m": (1.741, 73.0), "f": (1.735, 61.9)}  # stature [m], mass [kg]
SEGMENT_BODY = {"upper_arm": ("bodies", "humerus"), "forearm": ("bodies", "forearm"),
                "hand": ("hand",)}
STATURE_RANGE, MASS_RANGE = (1.0, 2.5), (30.0, 250.0)  # plausibility guards (m, kg)
SOURCES = {
    "de_leva": "de Leva 1996 J Biomech 29(9):1223-1230 Table 4 (upper arm, forearm, hand), as "
               "cross-checked in pilot-anthropometry.md 3.1 (BMClab/BMC data/BSP_ZdeLeva.txt @2367332f)",
    "opensim": "OpenSim Scale Tool, 'How Scaling Works' step 4: optimal fibre and tendon slack "
               "lengths scale with musculotendon length (pilot-anthropometry.md 4.1)",
    "mass^(2/3)": "PredSim AdaptOpenSimModel/scaleMuscleForce.m @0fb49509: max isometric force "
                  "~ mass^(2/3) (pilot-anthropometry.md 4.2a)",
    "volume": "Handsfield et al. 2014 J Biomech 47:631 muscle-volume regression V = 47.05 m h "
              "+ 1289.6 cm^3, force ~ V / l_opt as used with Rajagopal et al. 2016 "
              "(pilot-anthropometry.md 4.2b; lower-limb regression)",
}


class UnreachableGrip(PilotDataError):
    """The scaled arm cannot put the wrist on the (fixed) cyclic grip."""


@dataclass(frozen=True)
class Subject:
    """A pilot's anthropometry: stature [m], body mass [kg], sex ('m' or 'f'), and optional
    measured joint-centre segment lengths [m] (upper arm SJC-EJC, forearm EJC-WJC, hand
    WJC-MET3) that replace de Leva's stature-proportional ones."""
    stature: float
    mass: float
    sex: str
    upper_arm: float | None = None
    forearm: float | None = None
    hand: float | None = None

    def __post_init__(self):
        sex = {"male": "m", "female": "f"}.get(str(self.sex).lower(), str(self.sex).lower())
        if sex not in SEXES:
            raise ValueError(f"sex must be 'm' or 'f', got {self.sex!r}")
        object.__setattr__(self, "sex", sex)
        for name, (lo, hi), unit in (("stature", STATURE_RANGE, "m"), ("mass", MASS_RANGE, "kg")):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be between {lo:g} and {hi:g} {unit}, got {v!r}")
        for seg in DE_LEVA:
            v = getattr(self, seg)
            if v is not None and not (math.isfinite(v) and 0.02 <= v <= 0.6):
                raise ValueError(f"{seg} length must be between 0.02 and 0.6 m, got {v!r}")


@dataclass(frozen=True)
class SegmentProperties:
    """de Leva prediction for one segment: length [m], mass [kg], CoM distance from the
    proximal joint [m] and principal moments about the CoM (sag, trans, long) [kg m^2]."""
    length: float
    mass: float
    com: float
    moments: tuple


@dataclass
class ScaledPilot:
    """The scaled data document (TOML dict, file units), its validated parameters and the
    scale factors applied (for the population store)."""
    raw: dict
    params: PilotParams
    subject: Subject
    factors: dict = field(default_factory=dict)


def de_leva_segment(segment: str, sex: str, stature: float, mass: float,
                    length: float | None = None) -> SegmentProperties:
    """de Leva (1996) Table 4 for ``segment`` of a subject; the length is proportional to
    stature (reference-sample mean length * stature / reference stature) unless given."""
    mean_len, frac, com, radii = DE_LEVA[segment][sex]
    L = mean_len * stature / DE_LEVA_REFERENCE[sex][0] if length is None else length
    m = frac * mass
    return SegmentProperties(L, m, com * L, tuple(m * (r * L) ** 2 for r in radii))


def _joint_length(raw: dict, joint: str, child_of: str | None) -> float:
    """Distance between two joint centres of a body, from the file (SI)."""
    j = raw["joints"]
    far = _si(j[joint]["position_in_parent"], "position_in_parent")
    near = np.zeros(3) if child_of is None else _si(j[child_of]["position_in_child"], "position_in_child")
    return float(np.linalg.norm(far - near))


def default_subject(raw: dict | None = None) -> Subject:
    """The subject the default data stand for, from de Leva's male proportions: the body mass
    whose fractions give the file's arm segment masses (sum), and the stature whose
    proportional lengths give its upper arm + forearm (joint-centre lengths)."""
    raw = raw if raw is not None else _read(DEFAULT_PILOT_FILE)
    seg_mass = sum(_si(_node(raw, SEGMENT_BODY[s])["mass"], "mass") for s in DE_LEVA)
    mass = seg_mass / sum(DE_LEVA[s]["m"][1] for s in DE_LEVA)
    arm = _joint_length(raw, "elbow", "shoulder") + _joint_length(raw, "wrist", "elbow")
    stature = arm / (DE_LEVA["upper_arm"]["m"][0] + DE_LEVA["forearm"]["m"][0]) * DE_LEVA_REFERENCE["m"][0]
    return Subject(stature=stature, mass=mass, sex="m")


# ------------------------------------------------------------------------- unit helpers
def _si(node: dict, key: str) -> np.ndarray | float:
    v = np.asarray(node["value"], float) * unit_factor(node["unit"], KIND[key], key)
    return float(v) if v.ndim == 0 else v


def _set(node: dict, key: str, si_value, rule: str) -> None:
    """Write an SI value back in the node's own unit and note the scaling in its source."""
    v = np.asarray(si_value, float) / unit_factor(node["unit"], KIND[key], key)
    node["value"] = float(v) if v.ndim == 0 else v.tolist()
    node["source"] = f"{node['source']} | scaled: {rule}"


def _node(raw: dict, path: tuple) -> dict:
    for k in path:
        raw = raw[k]
    return raw


def _read(path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def base_document(base=None) -> tuple[dict, Path]:
    """(input data, path) of a base pilot: None (the bundled pilot), a TOML path, a
    ``PilotParams`` (its input data with its overrides: any model format), or a
    ``(data, path)`` pair."""
    if base is None:
        return _read(DEFAULT_PILOT_FILE), DEFAULT_PILOT_FILE
    if isinstance(base, PilotParams):
        return input_data(base), Path(base.path)
    if isinstance(base, tuple):
        return copy.deepcopy(base[0]), Path(base[1])
    return _read(base), Path(base)


def write_pilot(raw: dict, path) -> Path:
    """Write a pilot document as TOML (values in their units, with their sources)."""
    import tomli_w
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(tomli_w.dumps(raw))
    tmp.replace(path)
    return path


# ------------------------------------------------------------------------------ scaling
def scale_pilot(subject: Subject, base=None, strength_law: str = "mass^(2/3)",
                reference: Subject | None = None) -> ScaledPilot:
    """A pilot scaled from ``base`` (see ``base_document``; default: the bundled pilot) to
    ``subject``.

    ``reference`` is the subject the base data stand for (default: ``default_subject``).
    Raises ``UnreachableGrip`` if the scaled arm cannot reach the fixed cyclic grip."""
    if strength_law not in STRENGTH_LAWS:
        raise ValueError(f"strength_law must be one of {STRENGTH_LAWS}, got {strength_law!r}")
    raw0, path = base_document(base)
    ref = reference or default_subject(raw0)
    base_params = load_pilot_data(raw0, path)
    raw = copy.deepcopy(raw0)
    ids = _add_sources(raw)
    k, seg_f = _segment_factors(raw0, subject, ref)
    move = _Mover(k, _wrist(raw0), np.asarray(base_params.posture.shoulder))
    for seg in DE_LEVA:
        _scale_segment(raw, seg, k, seg_f[seg], move, ids["de_leva"])
    _scale_joints(raw, k, ids["de_leva"])
    shaped = load_pilot_data(raw, path)  # scaled geometry, default posture angles
    strength = _strength_factor(subject, ref, strength_law)
    ratios = _scale_muscles(raw, base_params, shaped, move, strength, strength_law, ids)
    angles = _solve_posture(raw, base_params, subject)
    raw["stick"]["pivot"] = {"value": np.asarray(base_params.stick.pivot).tolist(), "unit": "m",
                             "source": "assumption: cockpit fixed; the default pilot's stick pivot"}
    raw["meta"] = _meta(raw0, path, subject, ref, strength_law)
    params = load_pilot_data(raw, path)
    factors = {f"{s}_length_factor": k[s] for s in DE_LEVA}
    factors.update({f"{s}_mass_factor": seg_f[s]["mass"] for s in DE_LEVA})
    factors.update(trunk_length_factor=k["trunk"], strength_law_factor=strength,
                   musculotendon_length_factor_mean=float(np.mean(ratios)),
                   **{f"posture_{a}_deg": math.degrees(v) for a, v in angles.items()})
    return ScaledPilot(raw, params, subject, factors)


def _meta(raw0: dict, path: Path, s: Subject, ref: Subject, law: str) -> dict:
    base = raw0.get("meta", {}).get("name", path.stem)
    subject = {"stature_m": s.stature, "mass_kg": s.mass, "sex": s.sex,
               **{f"{g}_m": getattr(s, g) for g in DE_LEVA if getattr(s, g) is not None}}
    return {**raw0.get("meta", {}), "name": f"{base}_scaled",
            "description": f"{base} scaled to {_describe(s)} (pilotbdft.pilot.scaling)",
            "subject": subject, "strength_law": law,
            "reference_subject": {"stature_m": ref.stature, "mass_kg": ref.mass, "sex": ref.sex}}


def _describe(s: Subject) -> str:
    return f"stature {s.stature:.3f} m, mass {s.mass:.1f} kg, sex {s.sex}"


def _add_sources(raw: dict) -> dict:
    """Register the scaling sources under the next free S ids."""
    src = raw.setdefault("sources", {})
    n = max([int(k[1:]) for k in src if k[1:].isdigit()] + [0])
    ids = {}
    for i, (name, text) in enumerate(SOURCES.items(), start=n + 1):
        src[f"S{i}"] = text
        ids[name] = f"S{i}"
    return ids


def _segment_factors(raw: dict, s: Subject, ref: Subject):
    """Length factors (per segment and trunk) and per-segment mass/CoM/radius changes."""
    file_len = {"upper_arm": _joint_length(raw, "elbow", "shoulder"),
                "forearm": _joint_length(raw, "wrist", "elbow")}
    k, out = {"trunk": s.stature / ref.stature}, {}
    for seg in DE_LEVA:
        new = de_leva_segment(seg, s.sex, s.stature, s.mass, getattr(s, seg))
        old = de_leva_segment(seg, ref.sex, ref.stature, ref.mass)
        # measured lengths compare with the file's joint-centre lengths; the hand is lumped
        # into the stick and has none in the file, so de Leva's reference one stands in
        old_len = file_len.get(seg, old.length) if getattr(s, seg) is not None else old.length
        k[seg] = new.length / old_len
        _, f1, c1, r1 = DE_LEVA[seg][s.sex]
        _, f0, c0, r0 = DE_LEVA[seg][ref.sex]
        out[seg] = {"mass": (f1 * s.mass) / (f0 * ref.mass), "com_shift": (c1 - c0) * new.length,
                    "radius": (0.5 * (r1[0] / r0[0] + r1[1] / r0[1]), r1[2] / r0[2])}
    return k, out


@dataclass(frozen=True)
class _Mover:
    """Moves a native-frame point with its segment: humerus points about the GH centre
    (humerus origin), forearm points about the elbow (forearm origin), hand points (forearm
    frame) about the wrist, thorax/scapula points (airframe) about the GH centre."""
    k: dict
    wrist: np.ndarray
    gh: np.ndarray

    def __call__(self, p, seg: str) -> np.ndarray:
        p = np.asarray(p, float)
        if seg == "hand":
            return self.k["forearm"] * self.wrist + self.k["hand"] * (p - self.wrist)
        if seg == "trunk":
            return self.gh + self.k["trunk"] * (p - self.gh)
        return self.k[seg] * p


def _segment_axis(raw: dict, seg: str) -> np.ndarray:
    """Unit vector proximal -> distal joint in the body's (for the hand: forearm) frame."""
    j = raw["joints"]
    if seg == "upper_arm":
        a, b = j["shoulder"]["position_in_child"], j["elbow"]["position_in_parent"]
    else:  # neutral wrist: the hand continues the forearm's axis
        a, b = j["elbow"]["position_in_child"], j["wrist"]["position_in_parent"]
    d = _si(b, "position_in_parent") - _si(a, "position_in_child")
    return d / np.linalg.norm(d)


def _scale_segment(raw, seg, k: dict, f: dict, move: _Mover, src: str) -> None:
    body = _node(raw, SEGMENT_BODY[seg])
    _set(body["mass"], "mass", _si(body["mass"], "mass") * f["mass"],
         f"de Leva mass fraction x body mass ({src})")
    ckey = "com_in_forearm" if seg == "hand" else "com"
    com = move(_si(body[ckey], ckey), seg) + f["com_shift"] * _segment_axis(raw, seg)
    _set(body[ckey], ckey, com, f"moves with the segment; de Leva CoM fraction ({src})")
    I3 = _inertia_matrix(_si(body["inertia"], "inertia"))
    rt, rl = f["radius"]
    R = np.diag([rt, rl, rt])  # body y = long axis
    new = f["mass"] * k[seg] ** 2 * (R @ I3 @ R)
    flat = np.shape(body["inertia"]["value"]) != (3, 3)
    _set(body["inertia"], "inertia",
         [new[0, 0], new[1, 1], new[2, 2], new[0, 1], new[0, 2], new[1, 2]] if flat else new,
         f"m (r L)^2: mass, length and radius-of-gyration ratios ({src})")


def _inertia_matrix(v: np.ndarray) -> np.ndarray:
    if v.shape == (3, 3):
        return v
    xx, yy, zz, xy, xz, yz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _wrist(raw: dict) -> np.ndarray:
    return _si(raw["joints"]["wrist"]["position_in_parent"], "position_in_parent")


def _scale_joints(raw: dict, k: dict, src: str) -> None:
    """Joint centres move with their segments; the GH centre stays (cockpit fixed)."""
    j = raw["joints"]
    for jname, key, seg in (("shoulder", "position_in_child", "upper_arm"),
                            ("elbow", "position_in_parent", "upper_arm"),
                            ("elbow", "position_in_child", "forearm"),
                            ("wrist", "position_in_parent", "forearm")):
        _set(j[jname][key], key, k[seg] * _si(j[jname][key], key), f"segment length factor ({src})")


def _point_segment(frame: str, body: str) -> str:
    if frame == "humerus":
        return "upper_arm"
    if frame == "forearm":
        return "hand" if body == "stick" else "forearm"
    if frame == "airframe":
        return "trunk"
    raise PilotDataError(frame, "scaling has no rule for attachment points given in the stick frame")


def _line_length(params: PilotParams, ends: dict) -> float:
    a, b = (params.posture.to_airframe(frame, p) for frame, p in ends.values())
    return float(np.linalg.norm(b - a))


def _scale_muscles(raw, base: PilotParams, shaped: PilotParams, move: _Mover, strength: float,
                   law: str, ids: dict) -> list:
    """Attachment points with their segments; l0 and tendon slack with the straight
    musculotendon length in the default posture (OpenSim); f0 with the strength law."""
    ratios = []
    for m in raw["muscles"]:
        for h in m["heads"]:
            old, new = {}, {}
            for point, body in (("origin", m["origin_body"]), ("insertion", m["insertion_body"])):
                frame, p = h[point]["frame"], _si(h[point], point)
                old[point] = (frame, p)
                new[point] = (frame, move(p, _point_segment(frame, body)))
                _set(h[point], point, new[point][1], f"moves with its segment ({ids['de_leva']})")
            ratio = _line_length(shaped, new) / _line_length(base, old)
            ratios.append(ratio)
            for key in ("l0", "tendon_slack"):
                _set(h[key], key, ratio * _si(h[key], key),
                     f"x musculotendon length ratio {ratio:.6g} ({ids['opensim']})")
            f = strength / ratio if law == "volume" else strength
            _set(h["f0"], "f0", f * _si(h["f0"], "f0"), f"x {f:.6g}, strength law {law} ({ids[law]})")
    return ratios


def _strength_factor(s: Subject, ref: Subject, law: str) -> float:
    """f0 factor before any fibre-length division: (m/m0)^(2/3), or V/V0 (Handsfield)."""
    if law == "mass^(2/3)":
        return (s.mass / ref.mass) ** (2.0 / 3.0)
    volume = lambda x: 47.05 * x.mass * x.stature + 1289.6  # cm^3, mass kg, height m
    return volume(s) / volume(ref)


# ----------------------------------------------------------------------------- posture
def _wrist_in_airframe(angles: np.ndarray, geo: dict) -> np.ndarray:
    """Forward kinematics of params._forward_kinematics for posture angles (rad)."""
    flex, add, rot, elbow = angles
    R_h = rotation_x(add) @ rotation_z(flex) @ rotation_y(rot)
    R_f = R_h @ rotation_z(elbow)
    o_h = geo["shoulder"] - R_h @ geo["sh_child"]
    o_f = o_h + R_h @ geo["el_parent"] - R_f @ geo["el_child"]
    return o_f + R_f @ geo["wr_parent"]


def _elbow_for_reach(u: np.ndarray, w: np.ndarray, reach: float, e0: float, s: Subject) -> float:
    """Elbow flexion in [0, 180] deg whose GH-wrist distance |u + Rz(e) w| is ``reach``,
    the root nearest the default flexion ``e0``."""
    from scipy.optimize import brentq
    dist = lambda e: float(np.linalg.norm(u + rotation_z(e) @ w)) - reach
    grid = np.linspace(0.0, math.pi, 721)
    vals = np.array([dist(e) for e in grid])
    roots = [brentq(dist, a, b, xtol=1e-15) for a, b, fa, fb in zip(grid, grid[1:], vals, vals[1:])
             if fa == 0 or fa * fb < 0]
    if not roots:
        span = vals + reach
        raise UnreachableGrip("posture", f"cannot reach the grip: it is {reach:.3f} m from the GH "
                              f"centre, the arm spans {span.min():.3f}-{span.max():.3f} m over elbow "
                              f"flexion 0-180 deg (subject {_describe(s)})")
    return min(roots, key=lambda e: abs(e - e0))


def _shoulder_angles(R: np.ndarray) -> tuple:
    """(flexion, adduction, internal rotation) of R = Rx(add) Rz(flex) Ry(rot)."""
    return (math.asin(max(-1.0, min(1.0, -R[0, 1]))), math.atan2(R[2, 1], R[1, 1]),
            math.atan2(R[0, 2], R[0, 0]))


def _solve_posture(raw: dict, base: PilotParams, s: Subject) -> dict:
    """Posture angles that put the scaled wrist on the default grip, written back into
    ``raw`` in their units. The GH-wrist distance depends on the elbow alone: its flexion
    follows from the reach (the root nearest the default); the humerus then turns by the
    smallest rotation that points the arm at the grip (nearest to the default posture)."""
    j = raw["joints"]
    geo = {"shoulder": _si(j["shoulder"]["position_in_parent"], "position_in_parent"),
           "sh_child": _si(j["shoulder"]["position_in_child"], "position_in_child"),
           "el_parent": _si(j["elbow"]["position_in_parent"], "position_in_parent"),
           "el_child": _si(j["elbow"]["position_in_child"], "position_in_child"),
           "wr_parent": _si(j["wrist"]["position_in_parent"], "position_in_parent")}
    grip = np.asarray(base.posture.wrist, float)
    a = np.array([_si(raw["posture"][n], n) for n in POSTURE_ANGLES])
    if np.linalg.norm(_wrist_in_airframe(a, geo) - grip) > 1e-12:
        u, w = geo["el_parent"] - geo["sh_child"], geo["wr_parent"] - geo["el_child"]
        target = grip - geo["shoulder"]
        elbow = _elbow_for_reach(u, w, float(np.linalg.norm(target)), a[3], s)
        R0 = rotation_x(a[1]) @ rotation_z(a[0]) @ rotation_y(a[2])
        v = R0 @ (u + rotation_z(elbow) @ w)
        R = _align(v, target) @ R0
        flex, add, rot = _shoulder_angles(R)
        a = np.array([flex, add, rot, elbow])
        miss = np.linalg.norm(_wrist_in_airframe(a, geo) - grip)
        if not miss < 1e-9:
            raise UnreachableGrip("posture", f"no posture puts the wrist on the grip (miss {miss:.2e} m; "
                                  f"subject {_describe(s)})")
    out = {}
    for name, v in zip(POSTURE_ANGLES, a):
        if v != _si(raw["posture"][name], name):
            _set(raw["posture"][name], name, v, "re-solved: wrist on the fixed grip (elbow from the "
                 "reach, smallest humerus rotation from the default)")
        out[name] = float(v)
    return out


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the direction of a to that of b (Rodrigues)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis, c = np.cross(a, b), float(a @ b)
    s = np.linalg.norm(axis)
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        raise ValueError("the arm points away from the grip")  # not reached: posture near default
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K
