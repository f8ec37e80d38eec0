"""The pilot model as a documented, versioned JSON file (schema ``pilot-model``, version 1).

Three parts (``schema/pilot-model-1.schema.json`` is the JSON Schema):

* ``input``: the pilot data in the TOML file's structure (every number a ``{value, unit,
  source}`` table, overrides already merged). Authoritative: ``load_model_json`` rebuilds
  the model from it with the same reader as the TOML file, so export -> import gives the
  same ``PilotParams`` and the same equations.
* ``resolved``: the model as the equations use it (SI, derived: stick body with the hand,
  joint rest rotations, merged muscle heads), for other tools. On import it must agree with
  the model rebuilt from ``input``; an edit of one part only is reported, not guessed at.
* ``conventions``: the laws, frames and signs the numbers assume, in words (``CONVENTIONS``).

No absolute path is written: ``origin`` is the data file's name only.
"""
from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np

from pilotbdft.pilot.params import PilotDataError, PilotParams, input_data, load_pilot_data

__all__ = ["SCHEMA_NAME", "SCHEMA_VERSION", "CONVENTIONS", "schema", "export_model",
           "write_model_json", "load_model_json", "validate"]

SCHEMA_NAME = "pilotbdft/pilot-model"
SCHEMA_VERSION = 1
_RESOLVED = ("bodies", "joints", "stick", "muscles", "posture", "gravity", "alpha_joints")
_RTOL, _ATOL = 1e-9, 1e-12   # resolved vs rebuilt: room for a writer printing fewer digits

CONVENTIONS = {
    "units": "resolved: SI (m, kg, s, N, rad), except muscles[].pennation_deg in degrees. "
             "input: each number carries its unit; the reader converts to SI "
             "(m cm mm | kg g | rad deg | N | N/m | N*s/m | N*m/rad | N*m*s/rad | kg*m^2 | m/s^2 | 1).",
    "frames": "All right-handed. airframe = MoBL-ARMS thorax frame: x forward, y up, z right; "
              "origin on the midline 2.5 cm medial of and 7 mm below the right "
              "sternoclavicular joint; gravity along -y. humerus = MoBL humerus frame, origin "
              "at the glenohumeral centre. forearm = MoBL ulna frame, origin at the elbow "
              "centre (radius merged at pro_sup = 0). stick = origin at the pivot, axes "
              "parallel to the airframe with the stick centred, lever along +y to the grip "
              "(0, L, 0).",
    "rotations": "R_<body> maps body coordinates to airframe coordinates: "
                 "x_airframe = origin + R x_body. Reference posture: R_humerus = "
                 "Rx(shoulder_adduction) Rz(shoulder_flexion) Ry(humeral_internal_rotation), "
                 "R_forearm = R_humerus Rz(elbow_flexion), R_stick = I (stick centred, wrist "
                 "neutral); Rx, Ry, Rz are right-handed rotations about the named axis. "
                 "Quaternions are (w, x, y, z), Hamilton product, R(q) body -> reference. "
                 "Stick angle = rotation about airframe +x (positive moves the grip to +z, "
                 "right).",
    "joint_spring": "Spherical joints (3 rotational DOF each). Potential V = 2 v^T K v, v = "
                    "vector part of the unit quaternion of R_p^T R_c R_rest^T (R_p, R_c: "
                    "parent and child rotations; R_rest = joints.<j>.rest_rotation = R_p^T R_c "
                    "at the reference posture), K = diag(stiffness) in PARENT-body axes "
                    "(V = theta^T K theta / 2 for small rotations; conservative at any size). "
                    "Damping torque -diag(damping) w_rel, w_rel = R_p^T (w_c - w_p) in parent "
                    "axes. The joints in alpha_joints have stiffness and damping multiplied by "
                    "the task factor alpha. The joint points position_in_parent and "
                    "position_in_child coincide (rigid translational constraint).",
    "inertia": "bodies.<b>.inertia is the tensor about the body's centre of mass, in the "
               "body frame, com in the body frame. input inertias are [Ixx, Iyy, Izz, Ixy, "
               "Ixz, Iyz] tensor components (OpenSim order and sign) or a 3x3 matrix.",
    "stick": "resolved.stick lever_mass, grip_mass, lever_com, lever_inertia (about its COM), "
             "lever_inertia_about_axis, natural_frequency_hz and equivalent_grip_mass describe "
             "the BARE lever (thin tube + grip-head point mass, no hand), which the bare-stick "
             "model uses. spring = force_gradient L^2 [N m/rad] about the pivot axis; damping = "
             "2 damping_ratio sqrt(K_net I_axis) of the bare lever, K_net = spring + "
             "gravity_stiffness. resolved.bodies.stick is lever + lumped hand: the body the "
             "arm model uses.",
    "hand": "The hand is not a body: input.hand (mass, COM in the forearm frame at neutral "
            "wrist, inertia in the hand frame = forearm frame at neutral wrist) is lumped into "
            "the stick body at the reference posture; the wrist joint joins forearm and stick "
            "at the grip. Hand insertion points (muscles 7-10) are moved to the stick frame at "
            "the reference posture.",
    "excitation": "Input airframe_accel a(t) [m/s^2, airframe axes]; lateral = airframe z. "
                  "Each body gets the d'Alembert force -m a(t) and gravity m g at its centre "
                  "of mass (the airframe is the reference frame). BDFT = stick angle amplitude "
                  "/ lateral acceleration amplitude for a(t) = A sin(2 pi f t); phase relative "
                  "to a(t).",
    "initial_pose": "At stick angle theta the stick is Rx(theta) and the arm is at rest in "
                    "the posture that puts the wrist centre on the grip pivot + Rx(theta) "
                    "(0, L, 0) with the least joint-spring energy sum V (humerus and forearm "
                    "rotated from the reference posture); at theta = 0 it is the reference "
                    "posture.",
    "pivot": "The loop airframe-arm-stick-airframe is closed at the stick pivot. Default: a "
             "stiff spring-damper on the pivot's translation (pivot_stiffness [N/m], "
             "pivot_damping [N s/m]), a singular perturbation whose modes lie far above the "
             "BDFT band. Exact variant: a Lagrange multiplier with the velocity constraint "
             "stabilised as d/dt(v_rel) + beta v_rel = 0, beta = 20 1/s (a triple eigenvalue "
             "at -20 1/s that is not a physical mode).",
    "muscles": "Straight line from origin (in origin_body's frame) to insertion (in "
               "insertion_body's frame); Hill-type law (chapter eqs. 37-40) with the length "
               "normalised by the reference-posture line length by default; input heads are "
               "merged: f0 summed, l0, tendon_slack, pennation and points f0-weighted means "
               "of the included heads. Only enabled muscles are built.",
    "versioning": "schema_version is an integer; a reader refuses versions it does not know.",
}


def schema() -> dict:
    """The JSON Schema of the file format (packaged ``schema/pilot-model-1.schema.json``)."""
    text = resources.files(__package__).joinpath("schema", f"pilot-model-{SCHEMA_VERSION}.schema.json")
    return json.loads(text.read_text())


def export_model(params: PilotParams) -> dict:
    """The JSON document (a plain dict) for a pilot model."""
    from pilotbdft import __version__
    if params.data is None:
        raise ValueError("these PilotParams carry no input data (build them with load_pilot "
                         "or load_pilot_data)")
    d = params.to_dict()
    return {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION,
            "generator": f"pilotbdft {__version__}", "origin": Path(params.path).name,
            "conventions": dict(CONVENTIONS), "input": input_data(params),
            "resolved": {"units": d["units"], **{k: d[k] for k in _RESOLVED}}}


def write_model_json(params: PilotParams, path) -> Path:
    """Write ``export_model(params)`` to ``path`` (indented, floats exact)."""
    path = Path(path)
    path.write_text(json.dumps(export_model(params), indent=1) + "\n")
    return path


def validate(doc: dict, where: str = "<json>") -> None:
    """Check a document against the JSON Schema; raises PilotDataError naming the key."""
    import jsonschema
    if doc.get("schema_version") not in (None, SCHEMA_VERSION) and isinstance(doc, dict):
        raise PilotDataError(f"{where}: schema_version", f"version {doc['schema_version']!r} is "
                             f"not supported (this pilotbdft reads version {SCHEMA_VERSION})")
    err = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema()).iter_errors(doc))
    if err is not None:
        key = ".".join(str(p) for p in err.absolute_path) or "<root>"
        raise PilotDataError(f"{where}: {key}", err.message)


def load_model_json(path, overrides=None) -> PilotParams:
    """Read a pilot-model JSON file: validate, rebuild from ``input``, check ``resolved``."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise PilotDataError(str(path), f"not valid JSON: {exc}") from None
    validate(doc, path.name)
    params = load_pilot_data(doc["input"], path, overrides)
    if not overrides:
        rebuilt = params.to_dict()
        for key in _RESOLVED:
            _agree(doc["resolved"][key], rebuilt[key], f"resolved.{key}", path.name)
    return params


def _agree(given, rebuilt, key: str, where: str) -> None:
    """Raise if the file's resolved value differs from the one rebuilt from input."""
    problem = f"differs from the model rebuilt from 'input' ({rebuilt!r:.80}); edit input, " \
              "the resolved part is derived from it"
    if isinstance(rebuilt, dict):
        if not isinstance(given, dict) or set(given) != set(rebuilt):
            raise PilotDataError(f"{where}: {key}", problem)
        for k in rebuilt:
            _agree(given[k], rebuilt[k], f"{key}.{k}", where)
    elif isinstance(rebuilt, list) and rebuilt and isinstance(rebuilt[0], (dict, str, list)):
        if not isinstance(given, list) or len(given) != len(rebuilt):
            raise PilotDataError(f"{where}: {key}", problem)
        for i, (g, r) in enumerate(zip(given, rebuilt)):
            _agree(g, r, f"{key}[{i}]", where)
    elif isinstance(rebuilt, (int, float, list)) and not isinstance(rebuilt, bool):
        try:
            ok = np.allclose(np.asarray(given, float), np.asarray(rebuilt, float),
                             rtol=_RTOL, atol=_ATOL)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise PilotDataError(f"{where}: {key}", problem)
    elif given != rebuilt:
        raise PilotDataError(f"{where}: {key}", problem)
