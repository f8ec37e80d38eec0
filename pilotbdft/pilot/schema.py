"""The pilot data model: frozen SI dataclasses for bodies, joints, stick, muscles, posture.

Frames (see the TOML header): ``airframe`` (= MoBL thorax: x forward, y up, z right),
``humerus`` (origin GH), ``forearm`` (MoBL ulna frame, origin elbow) and ``stick``
(origin pivot, parallel to the airframe when centred; the hand is lumped into it).
Pure numpy; nothing here knows about bond graphs or CasADi.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["DEFAULT_PILOT_FILE", "FRAMES", "BODIES", "CHAIN", "POSTURE_ANGLES", "PilotDataError",
           "Body", "Joint", "Stick", "Muscle", "Posture", "PilotParams", "MuscleGeometry"]

DEFAULT_PILOT_FILE = Path(__file__).with_name("data") / "default_pilot.toml"
FRAMES = ("airframe", "humerus", "forearm", "stick")
BODIES = ("humerus", "forearm", "stick")
# The kinematic chain the forward kinematics assumes: joint -> (parent, child).
CHAIN = {"shoulder": ("airframe", "humerus"), "elbow": ("humerus", "forearm"),
         "wrist": ("forearm", "stick")}
POSTURE_ANGLES = ("shoulder_flexion", "shoulder_adduction", "humeral_internal_rotation",
                  "elbow_flexion")


class PilotDataError(ValueError):
    """Invalid pilot data. ``key`` is the offending key path (e.g. ``bodies.humerus.mass``)."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"{key}: {problem}")



def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a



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
    data: dict | None = field(default=None, repr=False)  # the input data, before overrides

    @property
    def enabled_muscles(self) -> list:
        return [m for m in self.muscles if m.enabled]

    def muscle(self, key) -> Muscle:
        """Muscle by number or label."""
        for m in self.muscles:
            if str(key) in (str(m.number), m.label):
                return m
        raise KeyError(key)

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
