"""Our joint spring-damper on MuJoCo ball joints (io/mjcf_passive.py), checked against
MuJoCo's own kinematics (finite differences of the potential, body angular velocities),
and the like-for-like anchor: MuJoCo's static sag and forced response of the passive arm
+ stick against our equilibrium and periodic solution of the same model."""
from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from pilotbdft.analysis.equilibrium import settle  # noqa: E402
from pilotbdft.analysis.steady.marching import fit_harmonic  # noqa: E402
from pilotbdft.analysis.steady.periodic import PeriodicProblem  # noqa: E402
from pilotbdft.analysis.steady.solve import periodic_sweep  # noqa: E402
from pilotbdft.io.mjcf import STICK_JOINT  # noqa: E402
from pilotbdft.io.mjcf_passive import (BallSprings, anchor_mjcf, ball_forced_response,  # noqa: E402
                                       settled_state)
from pilotbdft.mechanics.rotations import np_matrix_to_quat  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402
from pilotbdft.pilot.params import load_pilot  # noqa: E402

CHAIN = {"shoulder": (None, "humerus"), "elbow": ("humerus", "forearm"),
         "wrist": ("forearm", "wrist_link")}


def _rotations(m, qpos):
    """(parent, child) world rotation matrices per joint from MuJoCo's kinematics."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    R = lambda b: np.eye(3) if b is None else d.xmat[m.body(b).id].reshape(3, 3).copy()
    return {j: (R(p), R(c)) for j, (p, c) in CHAIN.items()}


def _deviation_quats(m, qpos):
    """Our q_dev = quat(R_p^T R_c (R_p0^T R_c0)^T) per joint, from world rotations alone."""
    now, rest = _rotations(m, qpos), _rotations(m, m.qpos0)
    return {j: np_matrix_to_quat(Rp.T @ Rc @ (rest[j][0].T @ rest[j][1]).T)
            for j, (Rp, Rc) in now.items()}


def _potential(m, qpos, p):
    """V = sum 2 v^T K v of our joint law, K diagonal in parent axes from the data file."""
    return sum(2 * q[1:] @ (np.asarray(p.joints[j].stiffness) * q[1:])
               for j, q in _deviation_quats(m, qpos).items())


def _random_pose(m, springs, rng, angle=1.2):
    qpos = m.qpos0.copy()
    for qa in springs.qadr:
        axis = rng.standard_normal(3)
        th = rng.uniform(0.2, angle)
        qpos[qa:qa + 4] = [np.cos(th / 2), *(np.sin(th / 2) * axis / np.linalg.norm(axis))]
    qpos[m.jnt_qposadr[m.joint(STICK_JOINT).id]] = rng.uniform(-0.5, 0.5)
    return qpos


def test_ball_export_carries_our_stiffness_and_damping():
    """joints="ball": three ball joints with no MJCF spring or damper and (K, D), alpha
    applied to the alpha joints, as user data; the closed loop and the masses unchanged;
    an unknown joint type is refused."""
    from pilotbdft.io.mjcf import to_mjcf
    p = load_pilot()
    m = mujoco.MjModel.from_xml_string(to_mjcf(p, joints="ball", alpha=0.5))
    assert m.nq == 13 and m.nv == 10 and m.neq == 1
    assert m.body_mass.sum() == pytest.approx(sum(b.mass for b in p.bodies.values()), rel=1e-9)
    for j in CHAIN:
        jid = m.joint(j).id
        s = 0.5 if j in p.alpha_joints else 1.0
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_BALL
        assert m.jnt_stiffness[jid] == 0 and np.all(m.dof_damping[m.jnt_dofadr[jid]:][:3] == 0)
        np.testing.assert_allclose(m.jnt_user[jid], s * np.r_[p.joints[j].stiffness, p.joints[j].damping],
                                   rtol=1e-9)
    with pytest.raises(ValueError, match="joints"):
        to_mjcf(p, joints="gimbal")


def test_spring_torque_is_minus_the_gradient_of_our_potential():
    """At random large rotations the spring torque equals -dV/dq along each MuJoCo dof
    (mj_integratePos, central differences, h = 1e-6: error ~ h^2 V''' ~ 1e-11 and rounding
    ~ 1e-16 V / h ~ 1e-9 N m), with V computed from MuJoCo's world rotations of parent and
    child and our stiffness in parent axes: an independent check of K' = Q0^T K Q0 and of
    the child-frame dof convention. The dofs of the stick and of the other joints get 0."""
    p = load_pilot()
    m = mujoco.MjModel.from_xml_string(anchor_mjcf(p))
    springs = BallSprings(m)
    rng = np.random.default_rng(11)
    h = 1e-6
    for _ in range(3):
        qpos = _random_pose(m, springs, rng)
        tau = np.zeros(m.nv)
        tau[springs.dofs] = springs.forces(qpos, np.zeros(m.nv))
        fd = np.zeros(m.nv)
        for k in range(m.nv):
            e = np.zeros(m.nv)
            e[k] = 1.0
            qp, qm = qpos.copy(), qpos.copy()
            mujoco.mj_integratePos(m, qp, e, h)
            mujoco.mj_integratePos(m, qm, e, -h)
            fd[k] = -(_potential(m, qp, p) - _potential(m, qm, p)) / (2 * h)
        assert np.max(np.abs(tau - fd)) < 1e-7 * max(1.0, np.max(np.abs(fd)))
        assert springs.energy(qpos) == pytest.approx(_potential(m, qpos, p), rel=1e-12)


def test_damper_torque_is_our_damping_on_the_parent_frame_velocity():
    """The damper's generalized force is -J^T D w_rel with w_rel = R_p^T (w_child -
    w_parent) from MuJoCo's body angular velocities (mj_objectVelocity, world frame) and
    D diagonal in the parent's (current) axes: J found column by column from unit qvel."""
    p = load_pilot()
    m = mujoco.MjModel.from_xml_string(anchor_mjcf(p))
    springs = BallSprings(m)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    qpos = _random_pose(m, springs, rng)
    qvel = rng.standard_normal(m.nv)

    def w_rel(v):
        d.qpos[:], d.qvel[:] = qpos, v
        mujoco.mj_forward(m, d)
        out = {}
        for j, (par, chi) in CHAIN.items():
            res = np.zeros((2, 6))
            for i, b in enumerate((par, chi)):
                if b is not None:
                    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, m.body(b).id, res[i], 0)
            Rp = np.eye(3) if par is None else d.xmat[m.body(par).id].reshape(3, 3)
            out[j] = Rp.T @ (res[1, :3] - res[0, :3])
        return out

    J = {j: np.zeros((3, m.nv)) for j in CHAIN}
    for k in range(m.nv):
        for j, w in w_rel(np.eye(m.nv)[k]).items():
            J[j][:, k] = w
    expected = -sum(J[j].T @ (np.asarray(p.joints[j].damping) * (J[j] @ qvel)) for j in CHAIN)
    got = np.zeros(m.nv)
    got[springs.dofs] = springs.forces(qpos, qvel) - springs.forces(qpos, np.zeros(m.nv))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def _ours_passive():
    """Our passive arm + stick with the pivot closed exactly (MuJoCo's hinge is exact)."""
    pm = build_pilot_model(muscles=False, soft_pivot=False)
    eq = pm.equations()
    pv = eq.param_vector({"alpha": 1.0})
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    return pm, eq, pv, x_eq


def test_static_sag_matches_our_equilibrium():
    """MuJoCo settles 8 s from the reference pose under gravity with our joint law (its
    own damping) to our equilibrium joint quaternions and stick angle. What separates them
    is the grip weld's static violation (MuJoCo's impedance is at most 0.9999, so a soft
    constraint gives a little under load; MuJoCo reports it as efc_pos, ~4e-8 at tc =
    0.5 ms): it moves the loop closure by that much, and the joints by that over lever
    arms of 0.25-0.5 m. Bound: 5 efc_pos (a 0.2 m lever) + 1e-9. Left out of it because
    they are far smaller: the transient (slowest mode 3.06 /s: e^-24 of the sag), the step
    (a fixed point of RK4 is an equilibrium whatever the step) and our equilibrium's
    tolerance (1e-10)."""
    pm, eq, pv, x_eq = _ours_passive()
    m = mujoco.MjModel.from_xml_string(anchor_mjcf(pm.params, timestep=5e-4))
    x0, d = settled_state(m, BallSprings(m), settle=8.0)
    assert np.max(np.abs(d.qvel)) < 1e-9                 # settled
    bound = 5 * np.max(np.abs(d.efc_pos)) + 1e-9
    theirs = _deviation_quats(m, d.qpos)
    sag = 0.0
    for j in CHAIN:
        ours = x_eq[eq.state_slices[pm.joint_springs[j].name]]
        sag = max(sag, 2 * np.linalg.norm(ours[1:]))
        np.testing.assert_allclose(theirs[j], ours / np.linalg.norm(ours), atol=bound)
    # resolving power: a frame error (K for Q0^T K Q0) would move q_dev by ~ the sag
    assert sag > 1e4 * bound
    stick = d.qpos[m.jnt_qposadr[m.joint(STICK_JOINT).id]]
    assert stick == pytest.approx(x_eq[eq.state_slices[pm.stick_state].start], abs=bound)


@pytest.mark.slow
def test_forced_gain_matches_our_periodic_solution():
    """Gain and phase of the stick at 0.8 and 8 Hz, 1 m/s^2 lateral: MuJoCo (RK4, 0.5 ms,
    stage-exact forcing) against our harmonic balance with the conserved quantities
    pinned from a tight march (agrees with CVODES rtol 1e-10 marching to 2e-8). MuJoCo's
    error is dominated by the grip weld's residual compliance ~ tc^2: estimated here from
    a second run at twice the time constant, e(tc) ~ |g(2 tc) - g(tc)| / 3, and the same
    for the phase. Bound: twice that, plus 2e-7 (relative gain; rad of phase) for RK4
    (~ (w dt)^4 / 120 ~ 5e-10), the fit and our reference."""
    freqs = np.array([0.8, 8.0])
    pm, eq, pv, x_eq = _ours_passive()
    i = eq.state_slices[pm.stick_state].start
    sol = periodic_sweep(PeriodicProblem(eq, x_eq, pv, 1.0, output_index=i), freqs,
                         pin_decay=1e-4, pin_rtol=1e-8, tol=1e-10)
    fits = [fit_harmonic(s.tau, s.theta, 1.0) for s in (sol[f] for f in sorted(sol))]
    gain, phase = np.array([h.gain for h in fits]), np.array([h.phase_deg for h in fits])
    dt = 5e-4
    g1, p1, _ = ball_forced_response(anchor_mjcf(pm.params, timestep=dt), freqs)
    g2, p2, _ = ball_forced_response(anchor_mjcf(pm.params, timestep=dt).replace(
        f'solref="{dt:.10g} 1"', f'solref="{2 * dt:.10g} 1"'), freqs)
    assert np.all(np.abs(g1 / gain - 1) < 2 * np.abs(g2 / g1 - 1) / 3 + 2e-7)
    assert np.all(np.abs(p1 - phase) < 2 * np.abs(p2 - p1) / 3 + np.degrees(2e-7))
