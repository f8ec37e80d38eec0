"""Our joint spring-damper on MuJoCo ball joints: the like-for-like MuJoCo anchor.

`to_mjcf(joints="ball")` writes shoulder, elbow and wrist as ball joints with no MJCF spring
or damper and our diagonal stiffness K and damping D (parent axes at rest) as each joint's
`user` data; `BallSprings(model)` applies our law (`mechanics.joints.rotational_spring`)
as a passive generalized force through `mujoco.set_mjcb_passive`.

Frames. MuJoCo's ball qpos q = (s, v) rotates the child from its rest frame (the body's
`quat` Q0 = R_p0^T R_c0 in the parent, our rest relative rotation), so the child's
orientation relative to the parent is Q0 R(q), and our deviation quaternion, the rotation
from rest in parent axes, is q_dev = q0 (x) q (x) q0*: the same scalar part, vector part
Q0 v. Our potential V = 2 v_dev^T K v_dev is therefore 2 v^T K' v, K' = Q0^T K Q0.
MuJoCo's ball qvel w is the relative angular velocity in the (moving) child frame, with
q' = q (x) (0, w) / 2, so v' = (s I + [v]x) w / 2 and the generalized force on w is

    tau_spring = -dV/dw-direction = -2 (s I - [v]x) K' v = -2 (s K'v - v x K'v).

Our damper acts on w_rel = R_p^T (w_child - w_parent) = Q0 R(q) w, in parent axes, with
the constant diagonal D, so the power -w_rel^T D w_rel gives

    tau_damper = -R(q)^T D' R(q) w,    D' = Q0^T D Q0.

Nothing here is an approximation: the callback reproduces our equations of the joints;
what remains different between the engines is the loop closure (MuJoCo's soft weld vs our
pivot), the integrator and the timestep. With `anchor_mjcf` (RK4, weld time constant = the
step) MuJoCo's passive arm + stick agrees with our periodic solution of the same model
(pivot closed exactly) to 8.8e-7 in the gain at 0.5 ms and 2.1e-7 at 0.25 ms over 20
frequencies 0.8-8 Hz (`benchmarks/periodic.py`; docs/interchange.md).
"""
from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

import numpy as np

from pilotbdft.io.mjcf import STICK_JOINT, airframe_rotation

_log = logging.getLogger(__name__)

__all__ = ["BallSprings", "passive_callback", "mujoco_warnings_logged", "anchor_mjcf",
           "settled_state", "ForcedRun", "cycle_fit", "forced_runs", "ball_forced_response",
           "stick_rollout", "mujoco_forced_response"]


def _quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _ball_force(q, w, K, D):
    """tau_spring + tau_damper (module docstring) of one joint, in plain floats: called at
    every integrator stage, where NumPy's per-call overhead on 3-vectors would dominate."""
    s, x, y, z = q
    n = (s * s + x * x + y * y + z * z) ** -0.5
    s, x, y, z = s * n, x * n, y * n, z * n
    a, b, c = w
    kx, ky, kz = (K[0] * x + K[1] * y + K[2] * z, K[3] * x + K[4] * y + K[5] * z,
                  K[6] * x + K[7] * y + K[8] * z)
    fx = -2 * (s * kx - y * kz + z * ky)                  # -2 (s K'v - v x K'v)
    fy = -2 * (s * ky - z * kx + x * kz)
    fz = -2 * (s * kz - x * ky + y * kx)
    cx, cy, cz = y * c - z * b, z * a - x * c, x * b - y * a          # v x w
    ux = a + 2 * (s * cx + y * cz - z * cy)                            # R(q) w
    uy = b + 2 * (s * cy + z * cx - x * cz)
    uz = c + 2 * (s * cz + x * cy - y * cx)
    ex, ey, ez = (D[0] * ux + D[1] * uy + D[2] * uz, D[3] * ux + D[4] * uy + D[5] * uz,
                  D[6] * ux + D[7] * uy + D[8] * uz)
    cx, cy, cz = y * ez - z * ey, z * ex - x * ez, x * ey - y * ex    # v x D'u
    return (fx - ex + 2 * (s * cx - y * cz + z * cy),                  # - R(q)^T D'u
            fy - ey + 2 * (s * cy - z * cx + x * cz),
            fz - ez + 2 * (s * cz - x * cy + y * cx))


class BallSprings:
    """Our rotational spring-damper (V = 2 v_dev^T K v_dev, damping D on w_rel in parent
    axes) on every ball joint of a MuJoCo model whose joint `user` data hold (K, D)
    (`to_mjcf(joints="ball")`). Call it as MuJoCo's passive callback (it adds to
    `qfrc_passive` and then calls `forcing(model, data)` if set), or use `forces` and
    `energy` directly."""

    def __init__(self, model, forcing=None):
        import mujoco
        balls = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL]
        if balls and model.nuser_jnt < 6:
            raise ValueError("the ball joints carry no (K, D) user data: export with "
                             "to_mjcf(joints='ball')")
        self.names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in balls]
        self.qadr = np.array([model.jnt_qposadr[j] for j in balls], int)
        self.dofs = np.array([model.jnt_dofadr[j] + np.arange(3) for j in balls], int).reshape(-1)
        self.K, self.D = [], []                   # K' = Q0^T K Q0, D' = Q0^T D Q0
        for j in balls:
            Q0 = _quat_matrix(model.body_quat[model.jnt_bodyid[j]])
            user = np.asarray(model.jnt_user[j][:6], float)
            self.K.append(Q0.T @ np.diag(user[:3]) @ Q0)
            self.D.append(Q0.T @ np.diag(user[3:]) @ Q0)
        self._joints = [(int(qa), int(da), tuple(K.ravel().tolist()), tuple(D.ravel().tolist()))
                        for qa, da, K, D in zip(self.qadr, self.dofs[::3], self.K, self.D)]
        contiguous = self.dofs.size and np.all(np.diff(self.dofs) == 1)
        self._target = slice(self.dofs[0], self.dofs[-1] + 1) if contiguous else self.dofs
        self.forcing = forcing

    def energy(self, qpos) -> float:
        """Spring energy (J) of all ball joints at qpos."""
        e = 0.0
        for qa, K in zip(self.qadr, self.K):
            q = np.asarray(qpos[qa:qa + 4], float)
            v = q[1:] / np.linalg.norm(q)
            e += 2 * v @ K @ v
        return float(e)

    def forces(self, qpos, qvel) -> np.ndarray:
        """Generalized passive force (N m) on the ball dofs (`self.dofs`), spring and
        damper, in MuJoCo's ball-dof coordinates (child-frame angular velocity)."""
        return np.array(self._forces(np.asarray(qpos, float).tolist(),
                                     np.asarray(qvel, float).tolist()))

    def _forces(self, qp, qv):
        out = []
        for qa, da, K, D in self._joints:
            out += _ball_force(qp[qa:qa + 4], qv[da:da + 3], K, D)
        return out

    def __call__(self, model, data):
        data.qfrc_passive[self._target] += self._forces(data.qpos.tolist(), data.qvel.tolist())
        if self.forcing is not None:
            self.forcing(model, data)


class passive_callback:
    """Context manager: `with passive_callback(fn): ...` installs fn as MuJoCo's passive
    callback (global to the process) and restores the previous one on exit; MuJoCo's
    warnings go to this module's log meanwhile (`mujoco_warnings_logged`)."""

    def __init__(self, fn):
        self.fn, self.previous, self.warnings = fn, None, mujoco_warnings_logged()

    def __enter__(self):
        import mujoco
        self.warnings.__enter__()
        self.previous = mujoco.get_mjcb_passive()
        mujoco.set_mjcb_passive(self.fn)
        return self.fn

    def __exit__(self, *exc):
        import mujoco
        mujoco.set_mjcb_passive(self.previous)
        self.warnings.__exit__(*exc)
        return False


@contextlib.contextmanager
def mujoco_warnings_logged():
    """MuJoCo's warnings (an unstable step, say) as warnings on this module's logger while
    the block runs, the previous handler restored after it. Without a handler MuJoCo
    appends them to MUJOCO_LOG.TXT in the working directory, outside the output folder.

    Returns
    -------
    context manager

    Examples
    --------
    >>> import mujoco
    >>> with mujoco_warnings_logged():
    ...     mujoco.get_mju_user_warning() is not None
    True
    """
    import mujoco
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: _log.warning("MuJoCo: %s", text))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _fit(t, y, f, amplitude, harmonics=3):
    """Gain and phase (deg, of sin) of the fundamental from a least-squares fit of a
    constant and `harmonics` harmonics (the higher ones so that they do not leak into the
    fundamental when the window is not exactly whole cycles of samples)."""
    cols = [np.ones_like(t)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(2 * np.pi * k * f * t), np.sin(2 * np.pi * k * f * t)]
    c, *_ = np.linalg.lstsq(np.column_stack(cols), y, rcond=None)
    return float(np.hypot(c[1], c[2]) / amplitude), float(np.degrees(np.arctan2(c[1], c[2])))


def anchor_mjcf(params=None, timestep=2.5e-4, gravity=True, z_up=False) -> str:
    """The passive arm + stick for the like-for-like anchor: ball joints (our law applied
    by `BallSprings`), RK4 at `timestep` (s), the grip weld's time constant equal to the
    step (MuJoCo's 2-step floor lifted) and the stick's inertia split half-half between
    the arm's last link and the hinged stick (the weld's residual compliance ~ (1 - d)
    tc^2 / m of the pair: smallest for equal halves); `z_up` as `MjcfOptions.z_up`."""
    from pilotbdft.io.mjcf import to_mjcf
    return to_mjcf(params, joints="ball", integrator="RK4", timestep=timestep,
                   weld_timeconst=timestep, link_share=0.5, gravity=gravity, z_up=z_up)


def settled_state(model, springs, settle=5.0):
    """MuJoCo's full physics state after `settle` s unforced from the reference pose (the
    static sag under gravity, our joint law installed); returns (state, data)."""
    import mujoco
    data = mujoco.MjData(model)
    with passive_callback(springs):
        mujoco.mj_resetData(model, data)
        mujoco.mj_step(model, data, int(round(settle / model.opt.timestep)))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, x0, spec)
    return x0, data


@dataclass(frozen=True)
class ForcedRun:
    """The forced runs of `ball_forced_response`, `io.mjcf_hill.hill_forced_response`
    and `stick_rollout`.

    Parameters
    ----------
    amplitude : float
        Airframe acceleration amplitude (m/s^2).
    axis : str
        Excitation axis (`vehicle.excitation`).
    duration : float
        Seconds simulated per frequency.
    fit_seconds : float
        The fit's window: the last whole cycles within it (s).
    settle : float
        Seconds of the unforced run from the reference pose first (s).

    Examples
    --------
    >>> ForcedRun(amplitude=0.2).axis
    'lateral'
    """
    amplitude: float = 1.0
    axis: str = "lateral"
    duration: float = 6.0
    fit_seconds: float = 2.0
    settle: float = 6.0


def cycle_fit(t, theta, freq, run: ForcedRun, end=None) -> tuple:
    """Gain and phase of the stick angle's fundamental on the last whole cycles within
    `run.fit_seconds` before `end` (constant + 3 harmonics, `_fit`).

    Parameters
    ----------
    t : ndarray
        Sample times (s), equally spaced.
    theta : ndarray
        The stick angle at `t` (rad).
    freq : float
        The excitation frequency (Hz).
    run : ForcedRun
        Amplitude (the gain's divisor) and the fit window.
    end : float, optional
        The window's end (s); default the last sample: a run of that duration.

    Returns
    -------
    tuple
        (gain rad/(m/s^2), phase deg of sin).

    Examples
    --------
    >>> t = np.arange(1, 2001) * 1e-3
    >>> g, ph = cycle_fit(t, 0.3 * np.sin(2 * np.pi * 2.0 * t + 0.1), 2.0, ForcedRun())
    >>> round(g, 9), round(ph, 6) == round(float(np.degrees(0.1)), 6)
    (0.3, True)
    """
    t, theta = np.asarray(t, float), np.asarray(theta, float)
    dt = t[1] - t[0]
    end = t[-1] if end is None else float(end)
    k = max(1, int(np.floor(run.fit_seconds * freq)))
    keep = (t > end - k / freq + 0.5 * dt) & (t <= end + 0.5 * dt)
    return _fit(t[keep], theta[keep], freq, run.amplitude)


def forced_runs(model, data, x0, callbacks, freqs, run: ForcedRun, progress=None) -> tuple:
    """One `mj_step` loop per frequency of `run.duration` s from the state `x0`, with the
    d'Alembert forces -m a(t) of a(t) = A sin(2 pi f t) along `run.axis` as `xfrc_applied`
    at every body's COM, set at each integrator stage's time (no hold over a step) by the
    `forcing` of `callbacks[1]`; `callbacks[0]` is installed as MuJoCo's passive callback.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The model and a data to run in.
    x0 : ndarray
        The start (mjSTATE_FULLPHYSICS), e.g. from `settled_state`.
    callbacks : tuple
        (root callback, the callback whose `forcing` carries the d'Alembert forces), e.g.
        (springs, springs) or (springs, hill) for `BallSprings(model, forcing=hill)`.
    freqs : array_like
        Frequencies (Hz).
    run : ForcedRun
        Amplitude, axis, duration and fit window (`cycle_fit`).
    progress : callable, optional
        Called with each frequency when it is done.

    Returns
    -------
    tuple
        (gain rad/(m/s^2), phase deg, seconds of the forced runs).

    Examples
    --------
    >>> import mujoco
    >>> m = mujoco.MjModel.from_xml_string(anchor_mjcf(timestep=2e-3))
    >>> springs = BallSprings(m)
    >>> x0, d = settled_state(m, springs, settle=0.01)
    >>> g, ph, s = forced_runs(m, d, x0, (springs, springs), [4.0],
    ...                        ForcedRun(duration=0.5, fit_seconds=0.5))
    >>> g.shape
    (1,)
    """
    import time

    import mujoco

    from pilotbdft.vehicle.excitation import get_axis
    root, host = callbacks
    direction = airframe_rotation(model) @ get_axis(run.axis).vector()          # world axes
    load = -model.body_mass[:, None] * direction[None, :]                       # N per m/s^2
    qadr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, STICK_JOINT)]
    nstep = int(round(run.duration / model.opt.timestep))
    t = np.arange(1, nstep + 1) * model.opt.timestep   # time of the state after each step
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    gains, phases = [], []
    t0 = time.perf_counter()
    with passive_callback(root):
        for f in np.asarray(freqs, float):
            host.forcing = _dalembert(load, run.amplitude, 2 * np.pi * f)
            mujoco.mj_setState(model, data, x0, spec)
            data.time = 0.0
            theta = np.empty(nstep)
            for n in range(nstep):
                mujoco.mj_step(model, data)
                theta[n] = data.qpos[qadr]
            g, ph = cycle_fit(t, theta, f, run)
            gains.append(g)
            phases.append(ph)
            if progress is not None:
                progress(f)
    host.forcing = None
    return np.array(gains), np.array(phases), time.perf_counter() - t0


def ball_forced_response(xml, freqs, amplitude=1.0, axis="lateral", duration=8.0,
                         fit_seconds=2.0, settle=5.0, progress=None):
    """Gain (rad/(m/s^2)) and phase (deg) of the stick hinge angle of a `to_mjcf(joints=
    "ball")` model (e.g. `anchor_mjcf()`) with our joint law (`BallSprings`) under
    a(t) = A sin(2 pi f t) along `axis` (`forced_runs`), from the static state reached
    after `settle` s unforced. `progress(f)` is called after each frequency. Returns
    (gain, phase_deg, seconds of the forced runs). Installs MuJoCo's (process-global)
    passive callback for the duration of the call."""
    import mujoco
    model = mujoco.MjModel.from_xml_string(xml) if isinstance(xml, str) else xml
    springs = BallSprings(model)
    x0, data = settled_state(model, springs, settle)
    return forced_runs(model, data, x0, (springs, springs), freqs,
                       ForcedRun(amplitude, axis, duration, fit_seconds, settle), progress)


def _dalembert(load, amplitude, w):
    def forcing(model, data):
        data.xfrc_applied[:, :3] = (amplitude * np.sin(w * data.time)) * load
    return forcing


def stick_rollout(xml, freqs, run=None, threads=2) -> tuple:
    """The stick hinge angle under a(t) = A sin(2 pi f t) along `run.axis`, by MuJoCo
    `rollout` of `run.duration` s per frequency (all frequencies batched), from the static
    state reached after `run.settle` s unforced, started from the model's first keyframe
    (its activations held as controls throughout: a plain reset would start, and run,
    with every muscle off). The d'Alembert forces -m a(t) at every body's COM are open-loop
    controls (`xfrc_applied`), held over each step at the step's midpoint value and scaled
    by 1 / sinc(w dt / 2), so that the held forcing's fundamental is A sin(w t) exactly (the
    hold's own error of ~(w dt)^2 / 24 would otherwise dominate RK4's).

    Parameters
    ----------
    xml : str or mujoco.MjModel
        The model (`to_mjcf`).
    freqs : array_like
        Frequencies (Hz).
    run : ForcedRun, optional
        Amplitude, axis, duration and settle (default ForcedRun()).
    threads : int
        Threads of `rollout`.

    Returns
    -------
    tuple
        (t s, after each step; theta rad, one row per frequency; seconds of the forced
        rollout, the settle not included).

    Examples
    --------
    >>> from pilotbdft.io.mjcf import to_mjcf
    >>> t, theta, s = stick_rollout(to_mjcf(with_pilot=False, timestep=1e-3), [2.0],
    ...                             ForcedRun(duration=0.5, settle=0.0), threads=1)
    >>> t.shape, theta.shape
    ((500,), (1, 500))
    """
    with mujoco_warnings_logged():   # not into MUJOCO_LOG.TXT in the working directory
        return _stick_rollout(xml, freqs, run, threads)


def _stick_rollout(xml, freqs, run, threads):
    """`stick_rollout`'s work."""
    import time

    import mujoco
    from mujoco import rollout

    from pilotbdft.vehicle.excitation import get_axis
    r = run or ForcedRun()
    model = mujoco.MjModel.from_xml_string(xml) if isinstance(xml, str) else xml
    data = [mujoco.MjData(model) for _ in range(max(1, threads))]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d0 = data[0]
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, d0, 0)
    else:
        mujoco.mj_resetData(model, d0)
    held = d0.ctrl.copy()
    mujoco.mj_step(model, d0, int(round(r.settle / model.opt.timestep)))
    x0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, d0, x0, spec)
    freqs = np.asarray(freqs, float)
    dt, nstep = model.opt.timestep, int(round(r.duration / model.opt.timestep))
    t = np.arange(1, nstep + 1) * dt                 # state after each step
    force_dir = airframe_rotation(model) @ get_axis(r.axis).vector()    # in world axes
    # rollout sets every control of the spec each step: the held activations (mjSTATE_CTRL
    # comes first in the state order), then the d'Alembert forces (XFRC_APPLIED)
    nu = model.nu
    ctrl = np.zeros((freqs.size, nstep, nu + model.nbody * 6))
    ctrl[:, :, :nu] = held
    # the control is held over each step: sampled at the step's midpoint, the held sine has
    # no half-step delay, and its fundamental is A sinc(w dt / 2) (the hold's Fourier
    # factor, exact; its images lie at 1/dt -+ f): scaled by 1 / sinc, the fundamental is A
    w = 2 * np.pi * freqs[:, None]
    a = (r.amplitude / np.sinc(w * dt / (2 * np.pi))) * np.sin(w * (t - 0.5 * dt)[None, :])
    for b, mass in enumerate(model.body_mass):
        ctrl[:, :, nu + 6 * b:nu + 6 * b + 3] = -mass * a[:, :, None] * force_dir[None, None, :]
    t0 = time.perf_counter()
    state, _ = rollout.rollout(model, data, np.tile(x0, (freqs.size, 1)), ctrl,
                               control_spec=mujoco.mjtState.mjSTATE_CTRL
                               | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
    elapsed = time.perf_counter() - t0
    qadr = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, STICK_JOINT)]
    return t, state[:, :, 1 + qadr], elapsed          # state = [time, qpos, qvel, ...]


def mujoco_forced_response(xml, freqs, amplitude=1.0, axis="lateral", duration=10.0,
                           fit_seconds=2.0, settle=5.0, threads=2):
    """Gain (rad/(m/s^2)) and phase (deg) of the stick hinge angle under a(t) =
    A sin(2 pi f t) along `axis`: `stick_rollout` of `duration` s per frequency after
    `settle` s unforced from the first keyframe, fitted on the last whole cycles within
    `fit_seconds` (`cycle_fit`). Returns (gain, phase_deg, seconds of the
    forced rollout)."""
    run = ForcedRun(amplitude, axis, duration, fit_seconds, settle)
    t, theta, elapsed = stick_rollout(xml, freqs, run, threads)
    fits = [cycle_fit(t, th, f, run) for f, th in zip(np.asarray(freqs, float), theta)]
    return np.array([g for g, _ in fits]), np.array([ph for _, ph in fits]), elapsed
