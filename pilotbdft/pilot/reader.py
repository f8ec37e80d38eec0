"""Pilot data file reader: TOML in, validated SI `PilotParams` out.

Every number is an inline table ``{ value, unit, source }``; unknown keys, wrong units,
untraceable sources, bad inertias and unreachable grips are reported by key path
(`PilotDataError`). Overrides merge SI numbers by key path before validation
(`overrides`).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pilotbdft.pilot.kinematics import arm_joint_centres, check_inertia, lever_inertia, stick_body
from pilotbdft.pilot.overrides import apply_overrides, deep_merge
from pilotbdft.pilot.schema import (CHAIN, DEFAULT_PILOT_FILE, FRAMES, POSTURE_ANGLES, Body, Joint,
                                    Muscle, PilotDataError, PilotParams, Posture, Stick, _frozen)
from pilotbdft.pilot.units import KIND, unit_factor

__all__ = ["load_pilot", "load_pilot_data", "with_overrides", "input_data"]

GRIP_TOLERANCE = 1e-3  # m, explicit pivot vs forward kinematics
S7_OBJECTIONABLE_MASS = 2.3  # kg, lower end of the S7 objectionable stick inertia
_SOURCE_ID = re.compile(r"\bS\d+\b")
_QUANTITY_KEYS = {"value", "unit", "source", "frame", "order", "note"}
_DOC_KEYS = {"note", "notes", "reasoning", "description", "convention", "frame"}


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
        value = _numeric(node["value"], key) * unit_factor(node["unit"], KIND[k], key)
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
    except UnicodeDecodeError:
        raise PilotDataError(str(path), "not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise PilotDataError(str(path), f"not valid TOML: {exc}") from exc
    return load_pilot_data(raw, path, overrides)


def load_pilot_data(data: Mapping, path: str | Path = "<data>",
                    overrides: Mapping | None = None) -> PilotParams:
    """``load_pilot`` for input data already parsed (the TOML file's structure, e.g. from a
    JSON export or an OpenSim import); ``path`` names where the data came from."""
    raw = copy.deepcopy(dict(data))
    overrides = copy.deepcopy(dict(overrides or {}))
    apply_overrides(raw, overrides)
    params = _build(raw, Path(path), overrides)
    return dataclasses.replace(params, data=copy.deepcopy(dict(data)))


def with_overrides(params: PilotParams, overrides: Mapping) -> PilotParams:
    """The pilot rebuilt from the same input data, with further SI overrides merged on top
    of its own.

    Parameters
    ----------
    params : PilotParams
        A pilot built by this reader (`load_pilot` or `load_pilot_data`).
    overrides : Mapping
        Nested SI overrides, addressed as in `load_pilot`.

    Returns
    -------
    PilotParams
        The new pilot; `params` is unchanged.

    Examples
    --------
    >>> longer = with_overrides(load_pilot(), {"stick": {"length": 0.6}})
    >>> longer.stick.length, load_pilot().stick.length
    (0.6, 0.5)
    """
    merged = copy.deepcopy(params.overrides)
    deep_merge(merged, overrides)
    if params.data is None:
        return load_pilot(params.path, merged)
    return load_pilot_data(params.data, params.path, merged)


def input_data(params: PilotParams) -> dict:
    """The input data of a pilot (the data file's structure) with its overrides applied.

    Parameters
    ----------
    params : PilotParams
        A pilot built by this reader.

    Returns
    -------
    dict
        A copy of the input data; ``load_pilot_data`` of it gives the same pilot.

    Examples
    --------
    >>> raw = input_data(with_overrides(load_pilot(), {"stick": {"length": 0.6}}))
    >>> load_pilot_data(raw).stick.length
    0.6
    """
    if params.data is None:
        raise ValueError("these PilotParams were not built by a reader and carry no input data")
    raw = copy.deepcopy(params.data)
    apply_overrides(raw, copy.deepcopy(params.overrides))
    return raw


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
    bodies = {**arm, "stick": stick_body(stick, hand, posture)}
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
                inertia=_frozen(check_inertia(tab.quantity("inertia", (3, 3)), tab.key("inertia"))),
                frame=tab.text("frame", ""))
    tab.finish()
    return body


def _read_hand(tab: _Table) -> dict:
    hand = {"mass": tab.quantity("mass", positive=True),
            "com_in_forearm": tab.quantity("com_in_forearm", (3,)),
            "inertia": check_inertia(tab.quantity("inertia", (3, 3)), tab.key("inertia"))}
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
    R_h, R_f, shoulder, o_h, elbow, o_f, wrist = arm_joint_centres(angles, j)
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
    com, inertia, i_axis = lever_inertia(L, m_l, r, m_g)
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


