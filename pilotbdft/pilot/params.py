"""Pilot data file loader: unit conversion, validation, reference-posture kinematics.

Reads a TOML file such as ``data/default_pilot.toml`` in which every number is an
inline table ``{ value, unit, source }`` and returns frozen, SI-unit dataclasses.
Pure numpy; nothing here knows about bond graphs or CasADi.

Frames (see the TOML header): ``airframe`` (= MoBL thorax: x forward, y up, z right),
``humerus`` (origin GH), ``forearm`` (MoBL ulna frame, origin elbow) and ``stick``
(origin pivot, parallel to the airframe when centred; the hand is lumped into it).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = [
    "DEFAULT_PILOT_FILE", "FRAMES", "PilotDataError", "Body", "Joint", "Stick", "Muscle",
    "Posture", "PilotParams", "MuscleGeometry", "load_pilot", "muscle_geometry_at_reference",
    "rotation_x", "rotation_y", "rotation_z", "si_unit",
]

DEFAULT_PILOT_FILE = Path(__file__).with_name("data") / "default_pilot.toml"
FRAMES = ("airframe", "humerus", "forearm", "stick")
BODIES = ("humerus", "forearm", "stick")
# The kinematic chain the forward kinematics assumes: joint -> (parent, child).
CHAIN = {"shoulder": ("airframe", "humerus"), "elbow": ("humerus", "forearm"),
         "wrist": ("forearm", "stick")}
POSTURE_ANGLES = ("shoulder_flexion", "shoulder_adduction", "humeral_internal_rotation",
                  "elbow_flexion")
GRIP_TOLERANCE = 1e-3  # m, explicit pivot vs forward kinematics
S7_OBJECTIONABLE_MASS = 2.3  # kg, lower end of the S7 objectionable stick inertia
_SOURCE_ID = re.compile(r"\bS\d+\b")


class PilotDataError(ValueError):
    """Invalid pilot data. ``key`` is the offending key path (e.g. ``bodies.humerus.mass``)."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"{key}: {problem}")


# ----------------------------------------------------------------------------- units
# kind -> {canonical unit: factor to SI}; the first unit of each kind is the SI one.
_UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "mass": {"kg": 1.0, "g": 1e-3},
    "angle": {"rad": 1.0, "deg": math.pi / 180},
    "force": {"N": 1.0},
    "lin_stiffness": {"N/m": 1.0},
    "lin_damping": {"N*s/m": 1.0},
    "rot_stiffness": {"N*m/rad": 1.0, "N*m/deg": 180 / math.pi},
    "rot_damping": {"N*m*s/rad": 1.0, "N*m*s/deg": 180 / math.pi},
    "inertia": {"kg*m^2": 1.0},
    "acceleration": {"m/s^2": 1.0},
    "dimensionless": {"1": 1.0},
}
_ALIASES = {
    "meter": "m", "metre": "m", "meters": "m", "metres": "m", "gram": "g",
    "degree": "deg", "degrees": "deg", "radian": "rad", "radians": "rad", "newton": "N",
    "Nm/rad": "N*m/rad", "Nm/deg": "N*m/deg", "Nms/rad": "N*m*s/rad", "Nms/deg": "N*m*s/deg",
    "Ns/m": "N*s/m", "kg*m2": "kg*m^2", "kgm^2": "kg*m^2", "m/s2": "m/s^2", "m*s^-2": "m/s^2",
    "-": "1", "": "1", "none": "1",
}
# key name -> kind of quantity (used for checking units and for SI overrides).
_KIND = {
    **{k: "mass" for k in ("mass", "lever_mass", "grip_mass")},
    **{k: "length" for k in ("com", "com_in_forearm", "position_in_parent", "position_in_child",
                             "pivot", "length", "lever_radius", "origin", "insertion", "l0",
                             "tendon_slack")},
    **{k: "angle" for k in (*POSTURE_ANGLES, "pennation")},
    "inertia": "inertia", "stiffness": "rot_stiffness", "damping": "rot_damping",
    "force_gradient": "lin_stiffness", "damping_ratio": "dimensionless",
    "pivot_stiffness": "lin_stiffness", "pivot_damping": "lin_damping", "f0": "force",
    "gravity": "acceleration",
}
_QUANTITY_KEYS = {"value", "unit", "source", "frame", "order", "note"}
_DOC_KEYS = {"note", "notes", "reasoning", "description", "convention", "frame"}


def _canonical_unit(unit: str) -> str:
    """Normalise spellings such as 'N·m/rad', 'N m/rad', 'kg m²' to the table's form."""
    u = unit.strip().replace("·", "*").replace("²", "^2").replace("**", "^").replace(".", "*")
    u = re.sub(r"\s+", "*", u)
    return _ALIASES.get(u, _ALIASES.get(u.lower(), u))


def _unit_factor(unit: Any, kind: str, key: str) -> float:
    if not isinstance(unit, str):
        raise PilotDataError(key, f"unit must be a string, got {unit!r}")
    table = _UNITS[kind]
    u = _canonical_unit(unit)
    if u not in table:
        raise PilotDataError(key, f"wrong unit {unit!r} for a {kind.replace('_', ' ')} "
                                  f"(expected one of {', '.join(table)})")
    return table[u]


def si_unit(key_name: str) -> str:
    """The SI unit the loader uses for a key name (e.g. 'stiffness' -> 'N*m/rad')."""
    return next(iter(_UNITS[_KIND[key_name]]))


# ------------------------------------------------------------------- rotations/helpers
def rotation_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


def rotation_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], float)


def rotation_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _shift_inertia(mass: float, d: np.ndarray) -> np.ndarray:
    """Parallel-axis term: inertia of a point mass at offset d from the reference point."""
    return mass * (d @ d * np.eye(3) - np.outer(d, d))


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Merge (mass, com, inertia about com) parts expressed in one frame."""
    m = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / m
    inertia = sum(p[2] + _shift_inertia(p[0], p[1] - com) for p in parts)
    return m, com, inertia


def _check_inertia(inertia: np.ndarray, key: str) -> np.ndarray:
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


# -------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True, eq=False)
class Body:
    """Rigid body: mass [kg], COM [m] and inertia about the COM [kg m^2], in its own frame."""
    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    frame: str = ""


@dataclass(frozen=True, eq=False)
class Joint:
    """Spherical joint. Stiffness [N m/rad] and damping [N m s/rad] about the parent axes.

    ``rest_rotation`` = R_parent^T R_child at the reference posture (zero elastic torque).
    """
    name: str
    parent: str
    child: str
    position_in_parent: np.ndarray
    position_in_child: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    rest_rotation: np.ndarray


@dataclass(frozen=True, eq=False)
class Stick:
    """Cyclic lever hinged about the airframe x axis at ``pivot`` (airframe coordinates).

    ``spring`` [N m/rad] = force_gradient L^2; ``damping`` [N m s/rad] from damping_ratio
    on the BARE lever (no hand) with K_net = spring + gravity_stiffness. ``lever_*`` and
    ``natural_frequency_hz``/``equivalent_grip_mass`` describe that bare lever; the stick
    BODY in ``PilotParams.bodies['stick']`` also holds the lumped hand.
    """
    length: float
    pivot: np.ndarray
    axis: np.ndarray
    grip_in_stick: np.ndarray
    spring: float
    damping: float
    pivot_stiffness: float
    pivot_damping: float
    lever_mass: float
    grip_mass: float
    lever_radius: float
    force_gradient: float
    damping_ratio: float
    lever_com: np.ndarray
    lever_inertia: np.ndarray
    lever_inertia_about_axis: float
    gravity_stiffness: float
    equivalent_grip_mass: float
    natural_frequency_hz: float


@dataclass(frozen=True, eq=False)
class Muscle:
    """Straight-line Hill muscle; points in their bodies' frames (``airframe`` allowed)."""
    number: int
    label: str
    name: str
    abbrev: str
    mobl_names: tuple[str, ...]
    origin_body: str
    origin: np.ndarray
    insertion_body: str
    insertion: np.ndarray
    f0: float
    l0: float
    tendon_slack: float
    pennation_deg: float
    optional: bool
    enabled: bool
    wraps_in_mobl: bool = False

    @property
    def pennation(self) -> float:
        """Pennation angle at optimal fibre length [rad]."""
        return math.radians(self.pennation_deg)


@dataclass(frozen=True, eq=False)
class Posture:
    """Reference posture: rotations airframe <- body and joint centres in the airframe."""
    R_humerus: np.ndarray
    R_forearm: np.ndarray
    R_stick: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    origins: dict
    angles: dict

    def pose(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(R airframe <- frame, frame origin in the airframe) at the reference posture."""
        rot = {"airframe": np.eye(3), "humerus": self.R_humerus,
               "forearm": self.R_forearm, "stick": self.R_stick}
        if frame not in rot:
            raise KeyError(f"unknown frame {frame!r}; expected one of {FRAMES}")
        return rot[frame], self.origins[frame]

    def to_airframe(self, frame: str, point) -> np.ndarray:
        R, o = self.pose(frame)
        return o + R @ np.asarray(point, float)

    def from_airframe(self, frame: str, point) -> np.ndarray:
        R, o = self.pose(frame)
        return R.T @ (np.asarray(point, float) - o)


@dataclass(frozen=True, eq=False)
class PilotParams:
    """Everything the pilot assembly needs, SI units, validated."""
    bodies: dict
    joints: dict
    stick: Stick
    muscles: list
    posture: Posture
    gravity: np.ndarray
    alpha_joints: tuple
    sources: dict
    source_of: dict
    path: Path
    overrides: dict = field(default_factory=dict)

    @property
    def enabled_muscles(self) -> list:
        return [m for m in self.muscles if m.enabled]

    def muscle(self, key) -> Muscle:
        """Muscle by number or label."""
        for m in self.muscles:
            if str(key) in (str(m.number), m.label):
                return m
        raise KeyError(key)

    def with_changes(self, overrides: Mapping) -> "PilotParams":
        """Reload the same file with further SI overrides merged on top of the current ones."""
        merged = copy.deepcopy(self.overrides)
        _deep_merge(merged, overrides)
        return load_pilot(self.path, merged)

    def to_dict(self) -> dict:
        """Plain JSON-serialisable dict (SI units; frames named in each body/point)."""
        out = {
            "units": "SI (m, kg, s, N, rad; pennation_deg in degrees)",
            "frames": {"airframe": "MoBL thorax: x forward, y up, z right",
                       "humerus": "origin GH", "forearm": "MoBL ulna, origin elbow",
                       "stick": "origin pivot, airframe axes when centred, hand lumped"},
            "bodies": {k: _plain(dataclasses.asdict(b)) for k, b in self.bodies.items()},
            "joints": {k: _plain(dataclasses.asdict(j)) for k, j in self.joints.items()},
            "stick": _plain(dataclasses.asdict(self.stick)),
            "muscles": [_plain(dataclasses.asdict(m)) for m in self.muscles],
            "posture": _plain(dataclasses.asdict(self.posture)),
            "gravity": _plain(self.gravity), "alpha_joints": list(self.alpha_joints),
            "sources": dict(self.sources), "source_of": dict(self.source_of),
            "path": str(self.path), "overrides": _plain(self.overrides),
        }
        return out


@dataclass(frozen=True, eq=False)
class MuscleGeometry:
    """A muscle's straight line at the reference posture, in the airframe."""
    number: int
    label: str
    origin: np.ndarray
    insertion: np.ndarray
    length: float
    l0_plus_slack: float

    @property
    def ratio(self) -> float:
        """Reference length / (l0 + tendon slack)."""
        return self.length / self.l0_plus_slack


def _plain(x):
    """numpy -> lists, tuples -> lists, recursively (JSON-friendly)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


# ---------------------------------------------------------------------------- overrides
def _deep_merge(dst: dict, src: Mapping) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _deep_merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def _matches(item: Any, key: Any) -> bool:
    """An element of a TOML array of tables addressed by number, label or mobl_name."""
    return isinstance(item, dict) and str(key) in {
        str(item.get(f)) for f in ("number", "label", "mobl_name") if f in item}


def _override_value(old: Any, key: str, value: Any) -> Any:
    """An override leaf: plain SI numbers become {value, unit=SI, source='override'}."""
    if isinstance(value, Mapping) and "value" in value:
        new = dict(value)
        if key in _KIND:
            new.setdefault("unit", si_unit(key))
        new.setdefault("source", "override")
        return new
    is_number = isinstance(value, (int, float, list, tuple, np.ndarray)) and not isinstance(value, bool)
    if is_number and (isinstance(old, dict) or key in _KIND):
        new = {"value": _plain(value), "unit": si_unit(key), "source": "override"}
        if isinstance(old, dict) and "frame" in old:
            new["frame"] = old["frame"]
        return new
    return copy.deepcopy(value)


def _apply_overrides(node: dict, overrides: Mapping, path: str) -> None:
    for key, value in overrides.items():
        kp = f"{path}.{key}" if path else str(key)
        old = node.get(key)
        if isinstance(old, list) and isinstance(value, Mapping):
            _override_items(old, value, kp)
        elif isinstance(value, Mapping) and "value" not in value:
            if old is None:
                node[key] = old = {}
            if not isinstance(old, dict) or "value" in old:
                raise PilotDataError(kp, "override is a table but the data file has a value here")
            _apply_overrides(old, value, kp)
        else:
            node[key] = _override_value(old, key, value)


def _override_items(items: list, overrides: Mapping, path: str) -> None:
    for ident, value in overrides.items():
        hit = [it for it in items if _matches(it, ident)]
        if len(hit) != 1 or not isinstance(value, Mapping):
            raise PilotDataError(f"{path}[{ident}]", "override must address exactly one entry "
                                                     "(by number, label or mobl_name) with a table")
        _apply_overrides(hit[0], value, f"{path}[{ident}]")


# ------------------------------------------------------------------------------ reader
class _Table:
    """A TOML table plus its key path. Remembers what was read so that leftover keys
    (typos such as 'stifnes') are reported instead of silently ignored."""

    def __init__(self, data: Any, path: str, ctx: "_Context"):
        if not isinstance(data, dict):
            raise PilotDataError(path or "<root>", f"expected a table, got {type(data).__name__}")
        self.data, self.path, self.ctx, self.used = data, path, ctx, set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str, default: Any = ...) -> Any:
        self.used.add(k)
        if k not in self.data:
            if default is ...:
                raise PilotDataError(self.key(k), "missing required key")
            return default
        return self.data[k]

    def sub(self, k: str) -> "_Table":
        return _Table(self.raw(k), self.key(k), self.ctx)

    def text(self, k: str, default: Any = ...) -> str:
        v = self.raw(k, default)
        if not isinstance(v, str):
            raise PilotDataError(self.key(k), f"expected a string, got {v!r}")
        return v

    def flag(self, k: str, default: Any = ...) -> bool:
        v = self.raw(k, default)
        if not isinstance(v, bool):
            raise PilotDataError(self.key(k), f"expected true/false, got {v!r}")
        return v

    def integer(self, k: str) -> int:
        v = self.raw(k)
        if isinstance(v, bool) or not isinstance(v, int):
            raise PilotDataError(self.key(k), f"expected an integer, got {v!r}")
        return v

    def quantity(self, k: str, shape: tuple = (), *, positive=False, nonneg=False):
        """An SI float (shape ()) or array from a {value, unit, source} inline table."""
        key, node = self.key(k), self.raw(k)
        if not isinstance(node, dict) or "value" not in node or "unit" not in node:
            raise PilotDataError(key, "expected an inline table { value = ..., unit = ..., source = ... }")
        extra = set(node) - _QUANTITY_KEYS
        if extra:
            raise PilotDataError(key, f"unknown field(s) {sorted(extra)} in quantity")
        self.ctx.record_source(key, node.get("source"))
        value = _numeric(node["value"], key) * _unit_factor(node["unit"], _KIND[k], key)
        value = _reshape(value, shape, key, k == "inertia")
        if positive and np.any(value <= 0):
            raise PilotDataError(key, f"must be positive (> 0), got {value.tolist()}")
        if nonneg and np.any(value < 0):
            raise PilotDataError(key, f"must be non-negative, got {value.tolist()}")
        return float(value) if shape == () else value

    def point_frame(self, k: str) -> str:
        frame = self.data[k].get("frame") if isinstance(self.data.get(k), dict) else None
        if frame not in FRAMES:
            raise PilotDataError(self.key(k), f"point needs frame = one of {FRAMES}, got {frame!r}")
        return frame

    def finish(self) -> None:
        extra = set(self.data) - self.used - _DOC_KEYS
        if extra:
            raise PilotDataError(self.key(sorted(extra)[0]), "unknown key (typo?)")


def _numeric(value: Any, key: str) -> np.ndarray:
    def bad(v):
        return isinstance(v, bool) or not isinstance(v, (int, float, list))
    flat = value if isinstance(value, list) else [value]
    flat = [x for row in flat for x in (row if isinstance(row, list) else [row])]
    if bad(value) or any(bad(x) or isinstance(x, list) for x in flat):
        raise PilotDataError(key, f"value must be a number or a list of numbers, got {value!r}")
    try:
        arr = np.array(value, dtype=float)
    except ValueError as exc:  # ragged lists
        raise PilotDataError(key, f"malformed array value {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise PilotDataError(key, f"non-finite number in {value!r}")
    return arr


def _reshape(value: np.ndarray, shape: tuple, key: str, is_inertia: bool) -> np.ndarray:
    if is_inertia and value.shape == (6,):
        xx, yy, zz, xy, xz, yz = value  # OpenSim order
        value = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if value.shape != shape:
        want = "6 values [xx yy zz xy xz yz] or a 3x3 matrix" if is_inertia else f"shape {shape}"
        raise PilotDataError(key, f"wrong size: expected {want}, got shape {value.shape}")
    return value


class _Context:
    """Collects key -> source strings and checks that every source is traceable."""

    def __init__(self, sources: dict):
        self.sources, self.source_of = sources, {}

    def record_source(self, key: str, source: Any) -> None:
        if not isinstance(source, str) or not source.strip():
            raise PilotDataError(key, "every number needs a non-empty 'source' string")
        ids = _SOURCE_ID.findall(source)
        unknown = [i for i in ids if i not in self.sources]
        if unknown:
            raise PilotDataError(key, f"source cites unknown id(s) {unknown}; add them to [sources]")
        if not ids and not source.lower().startswith(("assumption", "override")):
            raise PilotDataError(key, "source must cite an id of [sources] or start with "
                                      "'assumption:' (or be 'override')")
        self.source_of[key] = source


# ------------------------------------------------------------------------------ loader
def load_pilot(path: str | Path | None = None, overrides: Mapping | None = None) -> PilotParams:
    """Load, convert to SI and validate a pilot data file (default: the bundled one).

    ``overrides`` is a nested dict merged by key path, plain numbers in SI units, e.g.
    ``{"joints": {"wrist": {"stiffness": [3, 3, 5]}}}``; muscles and heads are addressed
    by number, label or MoBL name: ``{"muscles": {"DELT1": {"enabled": True}}}``.
    Raises ``PilotDataError`` naming the offending key.
    """
    path = Path(path) if path is not None else DEFAULT_PILOT_FILE
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise PilotDataError(str(path), f"not valid TOML: {exc}") from exc
    overrides = copy.deepcopy(dict(overrides or {}))
    _apply_overrides(raw, overrides, "")
    return _build(raw, path, overrides)


def _build(raw: dict, path: Path, overrides: dict) -> PilotParams:
    root = _Table(raw, "", _Context({}))
    root.raw("meta", {})
    root.ctx.sources = _read_sources(root)
    gravity = root.quantity("gravity", (3,))
    posture_tab = root.sub("posture")
    angles = _read_angles(posture_tab)
    bodies_tab = root.sub("bodies")
    arm = {n: _read_body(bodies_tab.sub(n), n) for n in ("humerus", "forearm")}
    bodies_tab.finish()
    hand = _read_hand(root.sub("hand"))
    joints_tab = root.sub("joints")
    jraw = {n: _read_joint(joints_tab.sub(n), n) for n in CHAIN}
    joints_tab.finish()
    stick_tab = root.sub("stick")
    posture = _forward_kinematics(angles, jraw, stick_tab)
    stick = _read_stick(stick_tab, posture, jraw, gravity)
    bodies = {**arm, "stick": _stick_body(stick, hand, posture)}
    joints = _make_joints(jraw, posture, stick)
    muscles = _read_muscles(root, posture)
    alpha = _read_alpha(root, joints)
    root.finish()
    return PilotParams(bodies=bodies, joints=joints, stick=stick, muscles=muscles,
                       posture=posture, gravity=_frozen(gravity), alpha_joints=alpha,
                       sources=dict(root.ctx.sources), source_of=dict(root.ctx.source_of),
                       path=path, overrides=overrides)


def _read_sources(root: _Table) -> dict:
    tab = root.sub("sources")
    for k in tab.data:
        tab.text(k)
    return dict(tab.data)


def _read_angles(tab: _Table) -> dict:
    angles = {k: tab.quantity(k) for k in POSTURE_ANGLES}
    tab.finish()
    return angles


def _read_body(tab: _Table, name: str) -> Body:
    body = Body(name=name, mass=tab.quantity("mass", positive=True),
                com=_frozen(tab.quantity("com", (3,))),
                inertia=_frozen(_check_inertia(tab.quantity("inertia", (3, 3)), tab.key("inertia"))),
                frame=tab.text("frame", ""))
    tab.finish()
    return body


def _read_hand(tab: _Table) -> dict:
    hand = {"mass": tab.quantity("mass", positive=True),
            "com_in_forearm": tab.quantity("com_in_forearm", (3,)),
            "inertia": _check_inertia(tab.quantity("inertia", (3, 3)), tab.key("inertia"))}
    tab.finish()
    return hand


def _read_joint(tab: _Table, name: str) -> dict:
    parent, child = tab.text("parent"), tab.text("child")
    for k, v in (("parent", parent), ("child", child)):
        if v not in FRAMES:
            raise PilotDataError(tab.key(k), f"unknown body {v!r} (expected one of {FRAMES})")
    if (parent, child) != CHAIN[name]:
        raise PilotDataError(tab.key("parent"), f"joint {name!r} must join {CHAIN[name][0]!r} -> "
                                                f"{CHAIN[name][1]!r}, got {parent!r} -> {child!r}")
    j = {"parent": parent, "child": child,
         "position_in_parent": tab.quantity("position_in_parent", (3,)),
         "stiffness": tab.quantity("stiffness", (3,), nonneg=True),
         "damping": tab.quantity("damping", (3,), nonneg=True)}
    # The wrist's child-side point is the grip, derived from the stick length.
    if name == "wrist" and tab.has("position_in_child"):
        raise PilotDataError(tab.key("position_in_child"), "derived (grip point (0, L, 0) of the "
                             "stick frame); remove it and set stick.length instead")
    if name != "wrist":
        j["position_in_child"] = tab.quantity("position_in_child", (3,))
    tab.finish()
    return j


def _forward_kinematics(angles: dict, j: dict, stick_tab: _Table) -> Posture:
    """Joint centres and body rotations at the reference posture (airframe coordinates)."""
    R_h = (rotation_x(angles["shoulder_adduction"]) @ rotation_z(angles["shoulder_flexion"])
           @ rotation_y(angles["humeral_internal_rotation"]))
    R_f = R_h @ rotation_z(angles["elbow_flexion"])
    shoulder = j["shoulder"]["position_in_parent"]
    o_h = shoulder - R_h @ j["shoulder"]["position_in_child"]
    elbow = o_h + R_h @ j["elbow"]["position_in_parent"]
    o_f = elbow - R_f @ j["elbow"]["position_in_child"]
    wrist = o_f + R_f @ j["wrist"]["position_in_parent"]
    length = stick_tab.quantity("length", positive=True)
    pivot = _check_grip(stick_tab, wrist, shoulder, length, j)
    origins = {"airframe": _frozen(np.zeros(3)), "humerus": _frozen(o_h),
               "forearm": _frozen(o_f), "stick": _frozen(pivot)}
    return Posture(R_humerus=_frozen(R_h), R_forearm=_frozen(R_f), R_stick=_frozen(np.eye(3)),
                   shoulder=_frozen(shoulder), elbow=_frozen(elbow), wrist=_frozen(wrist),
                   origins=origins, angles=dict(angles))


def _check_grip(tab: _Table, wrist, shoulder, length: float, j: dict) -> np.ndarray:
    """Pivot = wrist - L*y; an explicit pivot must put the grip on the wrist (1 mm)."""
    upper = np.linalg.norm(j["elbow"]["position_in_parent"] - j["shoulder"]["position_in_child"])
    fore = np.linalg.norm(j["wrist"]["position_in_parent"] - j["elbow"]["position_in_child"])
    if not tab.has("pivot"):
        return wrist - length * np.array([0.0, 1.0, 0.0])
    pivot = tab.quantity("pivot", (3,))
    grip = pivot + length * np.array([0.0, 1.0, 0.0])
    reach = np.linalg.norm(grip - shoulder)
    if reach > upper + fore:
        raise PilotDataError(tab.key("pivot"), f"unreachable grip: grip {grip.round(4).tolist()} m is "
                             f"{reach:.4f} m from the GH centre, more than upper arm + forearm "
                             f"= {upper + fore:.4f} m")
    miss = np.linalg.norm(grip - wrist)
    if miss > GRIP_TOLERANCE:
        raise PilotDataError(tab.key("pivot"), f"unreachable grip: pivot + L*y = {grip.round(4).tolist()} m "
                             f"but the posture puts the wrist at {wrist.round(4).tolist()} m "
                             f"(distance {miss * 1e3:.1f} mm > {GRIP_TOLERANCE * 1e3:.0f} mm); a consistent pivot "
                             f"is wrist - L*y = {(wrist - grip + pivot).round(4).tolist()} m, or omit stick.pivot")
    return pivot


def _read_stick(tab: _Table, posture: Posture, j: dict, gravity: np.ndarray) -> Stick:
    L = tab.quantity("length", positive=True)
    m_l, r = tab.quantity("lever_mass", positive=True), tab.quantity("lever_radius", positive=True)
    m_g = tab.quantity("grip_mass", nonneg=True)
    k_lin, zeta = tab.quantity("force_gradient", positive=True), tab.quantity("damping_ratio", nonneg=True)
    k_piv, c_piv = tab.quantity("pivot_stiffness", positive=True), tab.quantity("pivot_damping", nonneg=True)
    tab.finish()
    com, inertia, i_axis = _lever_inertia(L, m_l, r, m_g)
    spring = k_lin * L**2
    # Linearised gravity torque for a rotation about x: d2V/dtheta2 = m g_y h (< 0 upright).
    k_grav = float(gravity[1]) * (m_l + m_g) * com[1]
    k_net = spring + k_grav
    if k_net <= 0:
        raise PilotDataError(tab.key("force_gradient"), f"centring spring {spring:.2f} N*m/rad does not "
                             f"overcome the lever's gravity term {k_grav:.2f} N*m/rad")
    eq_mass = i_axis / L**2
    if eq_mass > S7_OBJECTIONABLE_MASS:
        warnings.warn(f"stick: equivalent grip mass {eq_mass:.2f} kg exceeds the S7 objectionable "
                      f"range 2.3-3.2 kg", stacklevel=3)
    return Stick(length=L, pivot=_frozen(posture.origins["stick"]), axis=_frozen([1.0, 0.0, 0.0]),
                 grip_in_stick=_frozen([0.0, L, 0.0]), spring=spring,
                 damping=2 * zeta * math.sqrt(k_net * i_axis), pivot_stiffness=k_piv,
                 pivot_damping=c_piv, lever_mass=m_l, grip_mass=m_g, lever_radius=r,
                 force_gradient=k_lin, damping_ratio=zeta, lever_com=_frozen(com),
                 lever_inertia=_frozen(inertia), lever_inertia_about_axis=i_axis,
                 gravity_stiffness=k_grav, equivalent_grip_mass=eq_mass,
                 natural_frequency_hz=math.sqrt(k_net / i_axis) / (2 * math.pi))


def _lever_inertia(L: float, m_l: float, r: float, m_g: float):
    """Thin-walled tube along +y from the pivot plus a point mass at the grip.

    Returns COM, inertia about the COM (stick frame) and inertia about the hinge (x)."""
    tube_I = m_l * np.diag([L**2 / 12 + r**2 / 2, r**2, L**2 / 12 + r**2 / 2])
    parts = [(m_l, np.array([0.0, L / 2, 0.0]), tube_I)]
    if m_g > 0:
        parts.append((m_g, np.array([0.0, L, 0.0]), np.zeros((3, 3))))
    m, com, inertia = _combine(parts)
    i_axis = inertia[0, 0] + m * (com[1] ** 2 + com[2] ** 2)
    return com, inertia, float(i_axis)


def _stick_body(stick: Stick, hand: dict, posture: Posture) -> Body:
    """Lever + hand. The hand frame = forearm frame (neutral wrist), so rotate by R_f."""
    R_f = posture.R_forearm
    hand_com = posture.from_airframe("stick", posture.to_airframe("forearm", hand["com_in_forearm"]))
    hand_I = R_f @ hand["inertia"] @ R_f.T  # stick frame = airframe orientation
    lever = (stick.lever_mass + stick.grip_mass, np.asarray(stick.lever_com), np.asarray(stick.lever_inertia))
    m, com, inertia = _combine([lever, (hand["mass"], hand_com, hand_I)])
    inertia = _check_inertia(0.5 * (inertia + inertia.T), "bodies.stick.inertia")
    return Body(name="stick", mass=m, com=_frozen(com), inertia=_frozen(inertia),
                frame="stick (origin pivot, airframe axes when centred); lever + lumped hand")


def _make_joints(j: dict, posture: Posture, stick: Stick) -> dict:
    j["wrist"]["position_in_child"] = np.asarray(stick.grip_in_stick)
    out = {}
    for name, d in j.items():
        Rp, Rc = posture.pose(d["parent"])[0], posture.pose(d["child"])[0]
        out[name] = Joint(name=name, parent=d["parent"], child=d["child"],
                          position_in_parent=_frozen(d["position_in_parent"]),
                          position_in_child=_frozen(d["position_in_child"]),
                          stiffness=_frozen(d["stiffness"]), damping=_frozen(d["damping"]),
                          rest_rotation=_frozen(Rp.T @ Rc))
    return out


# ----------------------------------------------------------------------------- muscles
def _read_muscles(root: _Table, posture: Posture) -> list:
    items = root.raw("muscles")
    if not isinstance(items, list) or not items:
        raise PilotDataError("muscles", "expected a non-empty array of tables [[muscles]]")
    muscles, seen = [], {}
    for i, item in enumerate(items):
        tag = item.get("label", i) if isinstance(item, dict) else i
        m = _read_muscle(_Table(item, f"muscles[{tag}]", root.ctx), posture)
        for attr in ("number", "label"):
            val = getattr(m, attr)
            if (attr, val) in seen:
                raise PilotDataError(f"muscles[{tag}].{attr}", f"duplicate muscle {attr} {val!r} "
                                     f"(also in muscles[{seen[(attr, val)]}])")
            seen[(attr, val)] = tag
        muscles.append(m)
    return sorted(muscles, key=lambda mm: mm.number)


def _read_muscle(tab: _Table, posture: Posture) -> Muscle:
    bodies = {}
    for k in ("origin_body", "insertion_body"):
        bodies[k] = tab.text(k)
        if bodies[k] not in FRAMES:
            raise PilotDataError(tab.key(k), f"unknown body {bodies[k]!r} (expected one of {FRAMES})")
    heads = _read_heads(tab, bodies, posture)
    f0 = sum(h["f0"] for h in heads)

    def mean(k):  # f0-weighted mean over the included heads
        return sum(h["f0"] * h[k] for h in heads) / f0
    m = Muscle(number=tab.integer("number"), label=tab.text("label"), name=tab.text("name"),
               abbrev=tab.text("abbrev"), mobl_names=tuple(h["mobl_name"] for h in heads),
               origin_body=bodies["origin_body"], origin=_frozen(mean("origin")),
               insertion_body=bodies["insertion_body"], insertion=_frozen(mean("insertion")),
               f0=f0, l0=mean("l0"), tendon_slack=mean("tendon_slack"),
               pennation_deg=math.degrees(mean("pennation")), optional=tab.flag("optional", False),
               enabled=tab.flag("enabled", True), wraps_in_mobl=tab.flag("wraps_in_mobl", False))
    tab.finish()
    if m.number < 1:
        raise PilotDataError(tab.key("number"), f"muscle number must be >= 1, got {m.number}")
    if m.origin_body == m.insertion_body:
        raise PilotDataError(tab.key("insertion_body"), "origin and insertion on the same body")
    return m


def _read_heads(tab: _Table, bodies: dict, posture: Posture) -> list:
    items = tab.raw("heads")
    if not isinstance(items, list) or not items:
        raise PilotDataError(tab.key("heads"), "expected at least one [[muscles.heads]] table")
    heads = []
    for i, item in enumerate(items):
        tag = item.get("mobl_name", i) if isinstance(item, dict) else i
        head = _read_head(_Table(item, f"{tab.path}.heads[{tag}]", tab.ctx), bodies, posture)
        if head is not None:
            heads.append(head)
    if not heads:
        raise PilotDataError(tab.key("heads"), "no head has include = true")
    return heads


def _read_head(tab: _Table, bodies: dict, posture: Posture) -> dict | None:
    """One MoBL muscle; its points are moved from their native frame to the muscle's bodies."""
    h = {"mobl_name": tab.text("mobl_name"), "f0": tab.quantity("f0", positive=True),
         "l0": tab.quantity("l0", positive=True), "tendon_slack": tab.quantity("tendon_slack", nonneg=True),
         "pennation": tab.quantity("pennation", nonneg=True)}
    if h["pennation"] >= math.pi / 2:
        raise PilotDataError(tab.key("pennation"), "pennation angle must be below 90 deg")
    for point, body in (("origin", bodies["origin_body"]), ("insertion", bodies["insertion_body"])):
        native = tab.quantity(point, (3,))
        h[point] = posture.from_airframe(body, posture.to_airframe(tab.point_frame(point), native))
    include = tab.flag("include", True)
    tab.finish()
    return h if include else None


def _read_alpha(root: _Table, joints: dict) -> tuple:
    alpha = root.raw("alpha_joints", ["shoulder", "wrist"])
    if not isinstance(alpha, list) or not all(isinstance(a, str) for a in alpha):
        raise PilotDataError("alpha_joints", f"expected a list of joint names, got {alpha!r}")
    unknown = [a for a in alpha if a not in joints]
    if unknown:
        raise PilotDataError("alpha_joints", f"unknown joint(s) {unknown} (joints: {list(joints)})")
    return tuple(alpha)


# ------------------------------------------------------------------- reference geometry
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
