"""Data-file numbers as symbolic parameters of the generated equations.

The assembly reads every number it uses through `Quantities`, keyed by the path of the
number in `PilotParams` (SI units), e.g. ``bodies.humerus.mass``, ``joints.wrist.stiffness``,
``muscles.BIC.f0``, ``posture.R_humerus``. A path chosen as symbolic becomes a CasADi
parameter of the model (declared under that path, nominal value as its default), so one
compiled model serves every value of it: ``eq.param_slices[path]`` is its slice of the
parameter vector. Paths not chosen stay numbers, exactly as before.

These are the model's quantities, after the loader's conversions: the stick body is the
lever plus the lumped hand, the stick spring is force_gradient * length^2, muscle points
are in their bodies' frames. Derivatives with respect to raw data-file entries chain
through the loader (see `pilotbdft.analysis.sensitivity`).

Inertias are 6 numbers (xx yy zz xy xz yz, about the COM, body frame); rotations 9
(row-major). The reference posture enters through `posture.R_*` and the joint positions
(body origins by the loader's forward kinematics) and `stick.pivot`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.pilot.params import PilotParams

__all__ = ["model_quantities", "Quantities", "select_paths"]

_INERTIA = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_UNITS = {"mass": "kg", "com": "m", "inertia": "kg*m^2", "stiffness": "N*m/rad",
          "damping": "N*m*s/rad", "position_in_parent": "m", "position_in_child": "m",
          "spring": "N*m/rad", "pivot_stiffness": "N/m", "pivot_damping": "N*s/m",
          "pivot": "m", "grip_in_stick": "m", "gravity": "m/s^2", "R_humerus": "1",
          "R_forearm": "1", "f0": "N", "origin": "m", "insertion": "m", "l0": "m",
          "tendon_slack": "m"}


def _inertia6(J) -> np.ndarray:
    return np.array([J[i, j] for i, j in _INERTIA], float)


def model_quantities(p: PilotParams) -> dict:
    """Every number the pilot assembly reads, by path, as flat SI arrays (in model order)."""
    q = {"gravity": np.asarray(p.gravity, float)}
    for name in ("humerus", "forearm", "stick"):
        b = p.bodies[name]
        q[f"bodies.{name}.mass"] = np.array([b.mass])
        q[f"bodies.{name}.com"] = np.asarray(b.com, float)
        q[f"bodies.{name}.inertia"] = _inertia6(np.asarray(b.inertia))
    for name, j in p.joints.items():
        for attr in ("stiffness", "damping", "position_in_parent"):
            q[f"joints.{name}.{attr}"] = np.asarray(getattr(j, attr), float).ravel()
        if name != "wrist":  # the wrist's child point is the grip (stick.grip_in_stick)
            q[f"joints.{name}.position_in_child"] = np.asarray(j.position_in_child, float)
    st = p.stick
    for attr in ("spring", "damping", "pivot_stiffness", "pivot_damping"):
        q[f"stick.{attr}"] = np.array([getattr(st, attr)])
    q["stick.pivot"] = np.asarray(st.pivot, float)
    q["stick.grip_in_stick"] = np.asarray(st.grip_in_stick, float)
    q["posture.R_humerus"] = np.asarray(p.posture.R_humerus, float).ravel()
    q["posture.R_forearm"] = np.asarray(p.posture.R_forearm, float).ravel()
    for mu in p.enabled_muscles:
        for attr in ("f0", "origin", "insertion", "l0", "tendon_slack"):
            q[f"muscles.{mu.label}.{attr}"] = np.atleast_1d(np.asarray(getattr(mu, attr), float))
    return q


def select_paths(available, symbolic) -> list:
    """None -> []; "all" -> every path; a list of paths or path prefixes (``joints``,
    ``bodies.humerus``) -> the matching paths, in model order. Unknown names raise."""
    if symbolic is None:
        return []
    if isinstance(symbolic, str):
        symbolic = list(available) if symbolic == "all" else [symbolic]
    chosen = set()
    for key in symbolic:
        hit = [a for a in available if a == key or a.startswith(key + ".")]
        if not hit:
            raise ValueError(f"unknown data-file quantity {key!r} for symbolic parameters "
                             f"(known: {', '.join(available)})")
        chosen.update(hit)
    return [a for a in available if a in chosen]


class Quantities:
    """Numbers of the assembly by path; symbolic ones are model parameters."""

    def __init__(self, model, params: PilotParams, symbolic=None):
        self.params, self.values = params, model_quantities(params)
        self.symbolic = select_paths(list(self.values), symbolic)
        self._sym = {}
        for path in self.symbolic:
            unit = _UNITS.get(path.rsplit(".", 1)[-1], "")
            self._sym[path] = model.param(path, self.values[path], unit, "data-file quantity")

    def is_symbolic(self, *prefixes) -> bool:
        """True when any symbolic path starts with one of the prefixes."""
        return any(s == p or s.startswith(p + ".") for s in self.symbolic for p in prefixes)

    def __call__(self, path: str, numeric):
        """The quantity at `path`: its parameter symbol (shaped like `numeric`) when
        symbolic, else `numeric` itself (the caller's number, untouched)."""
        if path not in self._sym:
            return numeric
        s = self._sym[path]
        if path.endswith(".inertia"):
            xx, yy, zz, xy, xz, yz = (s[i] for i in range(6))
            return ca.vertcat(ca.horzcat(xx, xy, xz), ca.horzcat(xy, yy, yz),
                              ca.horzcat(xz, yz, zz))
        if path.startswith("posture.R_"):
            return ca.reshape(s, 3, 3).T  # stored row-major
        return s[0] if s.numel() == 1 else s

    def reference_pose(self, frame: str):
        """(R airframe <- frame, origin) at the reference posture: the loader's numbers, or
        its forward kinematics in CasADi when the posture or joint positions are symbolic."""
        post = self.params.posture
        if frame not in ("humerus", "forearm") or not self.is_symbolic("posture", "joints"):
            return post.pose(frame)
        j = self.params.joints
        mul = lambda A, b: ca.mtimes(ca.SX(A), ca.reshape(ca.SX(b), 3, 1))
        R_h = ca.SX(self("posture.R_humerus", post.R_humerus))
        sh = lambda a: self(f"joints.shoulder.{a}", getattr(j["shoulder"], a))
        el = lambda a: self(f"joints.elbow.{a}", getattr(j["elbow"], a))
        o_h = ca.reshape(ca.SX(sh("position_in_parent")), 3, 1) - mul(R_h, sh("position_in_child"))
        if frame == "humerus":
            return R_h, o_h
        R_f = ca.SX(self("posture.R_forearm", post.R_forearm))
        elbow = o_h + mul(R_h, el("position_in_parent"))
        return R_f, elbow - mul(R_f, el("position_in_child"))
