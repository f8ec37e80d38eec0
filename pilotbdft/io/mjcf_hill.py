"""The chapter's muscle law and reflex on MuJoCo's spatial tendons: the muscled arm as a
like-for-like MuJoCo model.

`to_mjcf(muscles="callback", joints="ball")` (or `hill_mjcf()`, the anchor settings of
`io.mjcf_passive.anchor_mjcf`) writes one spatial tendon per muscle on our line of action
A -> B, with no MuJoCo actuator; each tendon's `user` data are (f0 N, l_norm m, vmax m/s).
`HillTendons` is a MuJoCo passive callback that applies, on every tendon,

    T = f0 (f3(l/l_n) + a f1(l/l_n) f2(v/vmax)),   a = clip(a0 + kp (l - l_op)/l_n + kv v/vmax, 0, 1)

(eqs. 38-40 and 57 of the chapter, `physiology.laws.chapter`, `physiology.hill`; no
activation dynamics, our default), with l = `ten_length`, v = `ten_velocity` (positive
lengthening, as our v = q.v_rel/|q|) and T > 0 pulling A and B together (our
`{name}.tension`). A tension does the power -T v, so its generalized force is -ten_J^T T,
added to `qfrc_passive` (MuJoCo calls the callback at the end of `mj_passive`, after
`ten_length`, `ten_J` and `ten_velocity` are computed, at every integrator stage).
`HillTendons(..., forcing=BallSprings...)` or `BallSprings(model, forcing=hill)` chains it
with our joint law; `hill_forced_response` does both and adds the d'Alembert forcing.

What differs from our model: the muscle length. Ours is the integrated state of the
parallel element (eq. 52), MuJoCo's the pose's; they agree as long as ours does not drift
(the pose-based length is our check of it). Everything else (geometry, strength, law,
reflex) is the same equations; what remains is the loop closure, the step and the fit, as
for the passive anchor.
"""
from __future__ import annotations

from math import atan as _atan, exp as _exp
from dataclasses import dataclass

import numpy as np

from pilotbdft.io.mjcf_passive import ForcedRun

__all__ = ["ReflexSetting", "HillTendons", "hill_mjcf", "operating_lengths", "ForcedRun",
           "hill_forced_response"]


@dataclass(frozen=True)
class ReflexSetting:
    """The reflex of eq. (57) on every tendon: a = clip(a0 + kp x + kv v, 0, 1).

    Parameters
    ----------
    a0 : float or array_like
        Activation at zero stretch and speed, one for all tendons or one per tendon.
    l_op : array_like or None
        Length (m) the stretch x = (l - l_op)/l_norm is measured from, one per tendon;
        None: the tendons' lengths at `qpos0` (the reference posture). Our default
        reading is the operating point: `operating_lengths` (MuJoCo's) or our
        `eq.param_slices["l_op"]` of `SweepRunner.param_vector`.
    kp, kv : float
        Reflex gains on stretch and on lengthening speed v = l'/vmax.

    Examples
    --------
    >>> ReflexSetting(0.05, kp=0.5).kv
    0.0
    """
    a0: object = 0.05
    l_op: object = None
    kp: float = 0.0
    kv: float = 0.0


def _tension(f0, l_norm, vmax, a0, l_op, kp, kv, length, velocity):
    """Our tension (N) in plain floats (called 16 times per integrator stage, where NumPy's
    per-call overhead would dominate)."""
    x, v = length / l_norm, velocity / vmax
    a = a0 + kp * (length - l_op) / l_norm + kv * v
    a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
    d = x - 0.95
    d2 = d * d
    w = 1 - (v if v < 0.9 else 0.9)     # the chapter law's clamp V_CLAMP (no value changed)
    w2 = 1 / (w * w)
    y = x - 0.22
    y2 = y * y
    y4 = y2 * y2
    return f0 * (1.3 * _atan(0.1 * y4 * y4 * y2)
                 + a * _exp(d2 - 40 * d2 * d2) * 1.6 * (1 - _exp(w2 * (0.1 - 1.1 * w2))))


class HillTendons:
    """The chapter's Hill muscle + reflex on every spatial tendon of a model exported with
    `to_mjcf(muscles="callback")` (tendon user data f0, l_norm, vmax), as MuJoCo's passive
    callback: adds -ten_J^T T to `qfrc_passive`, then calls `forcing(model, data)` if set.

    Parameters
    ----------
    model : mujoco.MjModel
        The exported model.
    reflex : ReflexSetting
        a0, l_op, kp, kv.
    forcing : callable, optional
        Called after the tendon forces, e.g. `BallSprings(model)` (which calls its own).

    Examples
    --------
    >>> import mujoco
    >>> m = mujoco.MjModel.from_xml_string(hill_mjcf())
    >>> hill = HillTendons(m, ReflexSetting(0.05))
    >>> len(hill.names), hill.tensions(hill.l_norm, np.zeros(16)).shape
    (16, (16,))
    """

    def __init__(self, model, reflex: ReflexSetting, forcing=None):
        import mujoco
        if model.ntendon == 0 or model.nuser_tendon < 3:
            raise ValueError("the model's tendons carry no (f0, l_norm, vmax) user data: "
                             "export with to_mjcf(muscles='callback')")
        if np.any(model.actuator_trntype == mujoco.mjtTrn.mjTRN_TENDON):
            raise ValueError("actuators already drive these tendons (a muscles=True export): "
                             "export with to_mjcf(muscles='callback')")
        n = model.ntendon
        self.names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, i) for i in range(n)]
        user = np.asarray(model.tendon_user[:, :3], float)
        self.f0, self.l_norm, self.vmax = user[:, 0].copy(), user[:, 1].copy(), user[:, 2].copy()
        if reflex.l_op is None:
            d = mujoco.MjData(model)
            mujoco.mj_kinematics(model, d)
            mujoco.mj_tendon(model, d)
            l_op = d.ten_length.copy()
        else:
            l_op = np.asarray(reflex.l_op, float)
        self.l_op = np.broadcast_to(l_op, (n,)).astype(float)
        self.a0 = np.broadcast_to(np.asarray(reflex.a0, float), (n,)).astype(float)
        self.kp, self.kv, self.nv = float(reflex.kp), float(reflex.kv), int(model.nv)
        self._muscles = [tuple(float(c[i]) for c in (self.f0, self.l_norm, self.vmax, self.a0, self.l_op))
                         + (self.kp, self.kv) for i in range(n)]
        if hasattr(model, "ten_J_rowadr"):        # MuJoCo >= 3.3: ten_J sparse, rows fixed
            self._rows = [(int(model.ten_J_rowadr[i]),
                           model.ten_J_colind[model.ten_J_rowadr[i]:][:model.ten_J_rownnz[i]].tolist())
                          for i in range(n)]
        else:                                     # older MuJoCo: dense nten x nv
            if mujoco.MjData(model).ten_J.size != n * self.nv:
                raise ValueError("this MuJoCo's tendon Jacobian layout is not known to HillTendons")
            self._rows = [(i * self.nv, list(range(self.nv))) for i in range(n)]
        self.forcing = forcing

    def tensions(self, lengths, velocities) -> np.ndarray:
        """Our tension of each tendon at given lengths and lengthening speeds.

        Parameters
        ----------
        lengths : array_like
            Tendon lengths (m), one per tendon.
        velocities : array_like
            Lengthening speeds (m/s), one per tendon.

        Returns
        -------
        ndarray
            Tensions (N, positive pulling A and B together).

        Examples
        --------
        >>> import mujoco
        >>> hill = HillTendons(mujoco.MjModel.from_xml_string(hill_mjcf()), ReflexSetting(0.0))
        >>> t = hill.tensions(hill.l_norm, np.zeros(16))     # a = 0: the passive f3(1) f0
        >>> bool(np.allclose(t, 1.3 * np.arctan(0.1 * 0.78 ** 10) * hill.f0))
        True
        """
        return np.array([_tension(*p, float(length), float(v)) for p, length, v in
                         zip(self._muscles, np.ravel(lengths), np.ravel(velocities))])

    def __call__(self, model, data):
        L, V, J = data.ten_length.tolist(), data.ten_velocity.tolist(), data.ten_J.ravel().tolist()
        out = [0.0] * self.nv
        for (f0, ln, vm, a0, lop, kp, kv), length, v, (adr, cols) in zip(self._muscles, L, V, self._rows):
            T = _tension(f0, ln, vm, a0, lop, kp, kv, length, v)
            for c in cols:
                out[c] -= T * J[adr]
                adr += 1
        data.qfrc_passive[:] += out
        if self.forcing is not None:
            self.forcing(model, data)


def hill_mjcf(params=None, timestep=5e-4, gravity=True) -> str:
    """The muscled arm + stick for the like-for-like comparison: `anchor_mjcf`'s settings
    (ball joints with our law, RK4 at `timestep` s, weld time constant = the step, stick
    inertia split half-half) plus the tendons for `HillTendons`.

    Parameters
    ----------
    params : PilotParams, optional
        The pilot (default the bundled one).
    timestep : float
        MuJoCo's step (s).
    gravity : bool
        False switches gravity off.

    Returns
    -------
    str
        The MJCF document (model "pilot_tendons": one spatial tendon per muscle, no actuator).

    Examples
    --------
    >>> '<spatial name="BIC"' in hill_mjcf()
    True
    """
    from pilotbdft.io.mjcf import to_mjcf
    return to_mjcf(params, joints="ball", integrator="RK4", timestep=timestep,
                   weld_timeconst=timestep, link_share=0.5, gravity=gravity, muscles="callback")


def _callbacks(model, reflex):
    from pilotbdft.io.mjcf_passive import BallSprings
    hill = HillTendons(model, reflex)
    return BallSprings(model, forcing=hill), hill


def _settle(model, reflex, settle):
    from pilotbdft.io.mjcf_passive import settled_state
    springs, hill = _callbacks(model, reflex)
    x0, data = settled_state(model, springs, settle)
    return springs, hill, x0, data


def operating_lengths(model, a0=0.05, settle=6.0) -> tuple:
    """MuJoCo's operating point: settled `settle` s unforced from the reference pose with
    a = a0 (kp = kv = 0), the static pose a0 holds, and the tendon lengths there (our
    operating-point reading of l_op: at that pose the stretch is zero whatever kp).

    Parameters
    ----------
    model : mujoco.MjModel
        A `to_mjcf(muscles="callback", joints="ball")` model.
    a0 : float or array_like
        The activations.
    settle : float
        Seconds of the unforced run.

    Returns
    -------
    tuple
        (tendon lengths m, largest |qvel| at the end, MjData at the end).

    Examples
    --------
    >>> import mujoco
    >>> m = mujoco.MjModel.from_xml_string(hill_mjcf(timestep=2e-3))
    >>> l_op, speed, _ = operating_lengths(m, settle=0.01)
    >>> l_op.shape
    (16,)
    """
    *_, data = _settle(model, ReflexSetting(a0, l_op=0.0), settle)
    return data.ten_length.copy(), float(np.max(np.abs(data.qvel))), data


def hill_forced_response(xml, reflex: ReflexSetting, freqs, run: ForcedRun | None = None) -> tuple:
    """Gain (rad/(m/s^2)) and phase (deg) of the stick hinge angle of the muscled export
    (`hill_mjcf()`) with our joint law, muscle law and reflex, under a(t) = A sin(2 pi f t):
    as `io.mjcf_passive.ball_forced_response` (d'Alembert forces at each integrator
    stage's time, one `mj_step` loop per frequency from the settled state, constant + 3
    harmonics fitted on the last whole cycles).

    Parameters
    ----------
    xml : str or mujoco.MjModel
        The model.
    reflex : ReflexSetting
        a0, l_op, kp, kv (l_op None: the reference posture's lengths).
    freqs : array_like
        Frequencies (Hz).
    run : ForcedRun, optional
        Amplitude, axis, durations.

    Returns
    -------
    tuple
        (gain, phase_deg, seconds of the forced runs).

    Examples
    --------
    >>> g, ph, s = hill_forced_response(hill_mjcf(timestep=2e-3), ReflexSetting(0.05), [4.0],
    ...                                 ForcedRun(duration=0.5, fit_seconds=0.5, settle=0.01))
    >>> g.shape
    (1,)
    """
    import mujoco

    from pilotbdft.io.mjcf_passive import forced_runs
    r = run or ForcedRun()
    model = mujoco.MjModel.from_xml_string(xml) if isinstance(xml, str) else xml
    springs, hill, x0, data = _settle(model, reflex, r.settle)
    return forced_runs(model, data, x0, (springs, hill), freqs, r)
