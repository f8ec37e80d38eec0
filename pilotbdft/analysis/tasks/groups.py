"""Reflex gains per muscle group: the linear pilot with one (kp, kv) pair per group.

The model's eq. (57) has one global pair (kp, kv). The linear pilot does not need more. At
a fixed state its Jacobians are affine in the gains (`analysis.tasks.gradient`), and each
muscle's reflex signal s_i = kp x_i + kv v_i enters the dynamics through one column:

    d[A; C]/dkp = sum_i u_i g_i,   d[A; C]/dkv = sum_i u_i h_i,

where g_i and h_i are the state gradients of muscle i's stretch and lengthening-speed
parts of its clip argument (`TaskPilot.node`), and u_i is how its signal enters the state
derivatives and outputs (through its Padé states, with a delay). g_i has muscle i's own
line states as support, disjoint from the other muscles', so each u_i follows from the
model's global derivative alone. The fit is checked: the kp derivative must be rebuilt
exactly, and the kv derivative, whose gradients h_i overlap, is predicted by the same u_i
(`SPLIT_TOL`). With per-muscle gains kp_i, kv_i the linear pilot is then

    [A; C](kp, kv) = [A; C](0, 0) + sum_i u_i (kp_i g_i + kv_i h_i),

with the activation rows slope_i (G0_i + kp_i g_i + kv_i h_i). The gains of a group's
muscles are equal (`groups`, read from pilotbdft/pilot/data/muscle_groups.toml). The
equilibrium does not move with the gains (zero stretch and lengthening speed there), so
it is the node's at zero gains. With every group at the same gains, the global pilot is
recovered (tests/test_tasks.py checks this against the model's own linearisation).

The nonlinear pilot has one global pair, so harmonic balance cannot check a per-group
optimum: its check reads "not evaluated".
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np

from pilotbdft.analysis.tasks.cost import INPUT_NAMES, OUTPUT_NAMES, TaskPilot

__all__ = ["GROUPS_FILE", "MuscleGroups", "load_groups", "GroupedTaskPilot", "SPLIT_TOL",
           "task_pilots"]

GROUPS_FILE = Path(__file__).resolve().parents[2] / "pilot" / "data" / "muscle_groups.toml"
SPLIT_TOL = 1e-8   # relative residual of the per-muscle split of the gain derivatives


@dataclass(frozen=True)
class MuscleGroups:
    """Named groups of muscles that share a reflex gain pair.

    Parameters
    ----------
    names : tuple of str
        Group names.
    members : tuple of tuple of str
        Muscle labels of each group.
    source : str
        Where the groups were read.

    Examples
    --------
    >>> g = MuscleGroups(("a", "b"), (("m1",), ("m2", "m3")))
    >>> g.matrix(["m1", "m2", "m3"]).tolist()
    [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]
    """
    names: tuple
    members: tuple
    source: str = ""

    def matrix(self, labels) -> np.ndarray:
        """Membership (muscles x groups): 1 where the muscle belongs to the group.

        Parameters
        ----------
        labels : sequence of str
            The model's muscle labels, in order.

        Returns
        -------
        ndarray
            Each row has exactly one 1.

        Examples
        --------
        >>> MuscleGroups(("a",), (("m1", "m2"),)).matrix(["m2", "m1"]).tolist()
        [[1.0], [1.0]]
        """
        labels = list(labels)
        M = np.zeros((len(labels), len(self.names)))
        for j, members in enumerate(self.members):
            for m in members:
                if m not in labels:
                    raise ValueError(f"muscle group {self.names[j]!r}: no muscle {m!r} in the "
                                     f"model (it has {labels})")
                M[labels.index(m), j] += 1.0
        bad = [labels[i] for i in np.flatnonzero(M.sum(axis=1) != 1.0)]
        if bad:
            raise ValueError(f"muscles not in exactly one group ({self.source or 'groups'}): {bad}")
        return M

    def to_dict(self) -> dict:
        """Plain-JSON form.

        Returns
        -------
        dict
            Group name -> its muscles, and the source.

        Examples
        --------
        >>> MuscleGroups(("a",), (("m1",),)).to_dict()["groups"]
        {'a': ['m1']}
        """
        return {"groups": {n: list(m) for n, m in zip(self.names, self.members)},
                "source": self.source}


def load_groups(path=None) -> MuscleGroups:
    """The muscle groups of a data file (default `GROUPS_FILE`).

    Parameters
    ----------
    path : path-like, optional
        A TOML file with ``[[groups]]`` tables (name, muscles, reasoning).

    Returns
    -------
    MuscleGroups
        The groups.

    Examples
    --------
    >>> load_groups().names[:2]
    ('shoulder_flexors', 'shoulder_extensors')
    """
    path = GROUPS_FILE if path is None else Path(path)
    try:
        doc = tomllib.loads(path.read_text())
        rows = doc["groups"]
        names = tuple(str(r["name"]) for r in rows)
        members = tuple(tuple(str(m) for m in r["muscles"]) for r in rows)
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"muscle groups {path}: cannot be read ({exc})") from exc
    return MuscleGroups(names, members, str(path.name))


class _Stand:
    """What `TaskPilot.terms` reads of a linear pilot: its growth rate."""

    def __init__(self, growth_rate, x):
        self.growth_rate, self.x = growth_rate, x


class GroupedTaskPilot(TaskPilot):
    """The linear pilot with one gain pair per muscle group: theta = (kp_1..kp_G,
    kv_1..kv_G, c); a theta of three values (kp, kv, c) gives every group the same pair.

    Parameters
    ----------
    pm : PilotModel
        The pilot model; with a reflex delay, its Padé form.
    groups : MuscleGroups
        The groups.
    options : CostOptions, optional
        Effort weight, disturbance and alpha.
    reference : dict, optional
        The reference pilot's terms (default: this pilot's at `cost.REFERENCE`).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.tasks.cost import C_MIN
    >>> tp = GroupedTaskPilot(build_pilot_model(), load_groups())
    >>> theta = (0.5,) * 6 + (0.1,) * 6 + (C_MIN,)
    >>> a, b = tp.cost("position", theta), TaskPilot(build_pilot_model()).cost("position",
    ...                                                                       (0.5, 0.1, C_MIN))
    >>> bool(abs(a / b - 1) < 1e-6)
    True
    """

    def __init__(self, pm, groups: MuscleGroups, options=None, reference=None):
        self.groups = groups
        self.membership = groups.matrix(pm.muscle_labels)
        self._splits = {}
        super().__init__(pm, options, reference)

    @property
    def gain_names(self) -> list:
        """Names of the gains in theta's order (kp per group, then kv per group)."""
        return [f"kp_{g}" for g in self.groups.names] + [f"kv_{g}" for g in self.groups.names]

    def _muscle_gains(self, theta):
        theta = [float(v) for v in theta]
        G = len(self.groups.names)
        if len(theta) == 3:
            theta = [theta[0]] * G + [theta[1]] * G + [theta[2]]
        if len(theta) != 2 * G + 1:
            raise ValueError(f"theta: {2 * G + 1} values (kp and kv per group, c) or 3, "
                             f"got {len(theta)}")
        kp, kv = np.array(theta[:G]), np.array(theta[G:2 * G])
        return self.membership @ kp, self.membership @ kv, theta[-1]

    def split(self, c) -> dict:
        """The zero-gain pilot of the node at c and the per-muscle columns u_i (cached).

        Parameters
        ----------
        c : float
            The co-contraction.

        Returns
        -------
        dict
            "A", "B", "C", "D" of the io pilot at zero gains, "U" (rows of A then C, one
            column per muscle), the clip slopes, the state and the split's residual.
        """
        key = float(c)
        if key not in self._splits:
            (A, B, C, D), dirs, nd = self._model_directions((0.0, 0.0, key))
            n, m = A.shape[0], len(self.pm.muscles)
            ny = C.shape[0] - m     # the io outputs above the activation rows
            _, Gp, Gv = nd["grads"]
            dp = np.vstack([dirs[0][0], dirs[0][2][:ny]])
            dv = np.vstack([dirs[1][0], dirs[1][2][:ny]])
            U = np.zeros((n + ny, m))
            for i in range(m):
                cols = np.flatnonzero(Gp[i])
                U[:, i] = dp[:, cols] @ Gp[i, cols] / float(Gp[i, cols] @ Gp[i, cols])
            scale = max(np.abs(dp).max(), np.abs(dv).max(), 1e-300)
            residual = max(np.abs(dp - U @ Gp).max(), np.abs(dv - U @ Gv).max(),
                           *(np.abs(d[k]).max() for d in dirs for k in (1, 3))) / scale
            if residual > SPLIT_TOL:
                raise ValueError(f"the gain derivatives do not split per muscle (relative "
                                 f"residual {residual:.2g} > {SPLIT_TOL:g}): per-group gains "
                                 "need a reflex that enters through each muscle's signal")
            lp0 = self._model_full((0.0, 0.0, key))[0]
            self._splits[key] = {"A": A, "B": B, "C": C[:ny], "D": D[:ny], "U": U, "n": n,
                                 "slopes": lp0.slopes, "x": lp0.x, "residual": residual}
        return self._splits[key]

    def _full(self, theta):
        kp, kv, c = self._muscle_gains(theta)
        nd, sp = self.node(c), self.split(c)
        G0, Gp, Gv = nd["grads"]
        K = kp[:, None] * Gp + kv[:, None] * Gv
        AC = np.vstack([sp["A"], sp["C"]]) + sp["U"] @ K
        A, C = AC[:sp["n"]], AC[sp["n"]:]
        Ca = sp["slopes"][:, None] * (G0 + K)
        from pilotbdft.analysis.linear.pilot import UnstableEquilibrium
        from pilotbdft.analysis.tasks.cost import NEUTRAL_TOL
        lam = np.linalg.eigvals(A)
        lam = lam[np.abs(lam) > NEUTRAL_TOL]   # the redundant coordinates' neutral modes out
        k = int(np.argmax(lam.real))
        if lam[k].real > 0:
            stick = float(sp["x"][self.eq.state_slices[self.pm.stick_state].start])
            raise UnstableEquilibrium(lam[k], stick)
        sys = control.ss(A, sp["B"], C, sp["D"], inputs=INPUT_NAMES, outputs=OUTPUT_NAMES)
        return _Stand(float(lam[k].real), sp["x"]), sys, Ca, nd

    def gain_directions(self, theta) -> tuple:
        """The full pilot at theta and its derivatives in each group's kp, then kv.

        Parameters
        ----------
        theta : sequence of float
            (kp_1..kp_G, kv_1..kv_G, c) or (kp, kv, c).

        Returns
        -------
        tuple
            ((A, B, C, D), [(dA, dB, dC, dD) per gain], nd), C and D with activation rows.
        """
        _, sys, Ca, nd = self._full(theta)
        sp = self.split(self._muscle_gains(theta)[2])
        _, Gp, Gv = nd["grads"]
        zeros = np.zeros((Ca.shape[0], sys.ninputs))
        full = (sys.A, sys.B, np.vstack([sys.C, Ca]), np.vstack([sys.D, zeros]))
        dirs = []
        for G in (Gp, Gv):
            for j in range(self.membership.shape[1]):
                dK = self.membership[:, j][:, None] * G
                dAC = sp["U"] @ dK
                dirs.append((dAC[:sp["n"]], np.zeros_like(sys.B),
                             np.vstack([dAC[sp["n"]:], sp["slopes"][:, None] * dK]),
                             np.zeros_like(full[3])))
        return full, dirs, nd


def task_pilots(pm, cost, search) -> dict:
    """The linear pilots a search runs on: alpha -> pilot, one per value of
    `TaskOptions.alpha_grid` (or `CostOptions.alpha` alone), per-group gains when
    `TaskOptions.gain_groups`; all share the reference pilot at `CostOptions.alpha`.

    Parameters
    ----------
    pm : PilotModel
        The pilot model (with a reflex delay, its Padé form).
    cost : CostOptions
        Effort weight, disturbance and the reference's alpha.
    search : TaskOptions
        The alpha grid and whether gains are per group.

    Returns
    -------
    dict
        alpha -> TaskPilot (or GroupedTaskPilot).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.tasks.cost import CostOptions
    >>> from pilotbdft.analysis.tasks.optimize import TaskOptions
    >>> pilots = task_pilots(build_pilot_model(), CostOptions(), TaskOptions())
    >>> list(pilots), type(pilots[1.0]).__name__
    ([1.0], 'TaskPilot')
    """
    import dataclasses
    ref = TaskPilot(pm, cost)
    groups = load_groups() if search.gain_groups else None
    pilots = {}
    for a in (tuple(search.alpha_grid) or (cost.alpha,)):
        a = float(a)
        options = dataclasses.replace(cost, alpha=a)
        if groups is None:
            pilots[a] = ref if a == float(cost.alpha) else TaskPilot(pm, options, ref.reference)
            continue
        pilots[a] = GroupedTaskPilot(pm, groups, options, ref.reference)
        if a == float(cost.alpha):
            pilots[a]._nodes = ref._nodes   # the same posture solutions
    return pilots
