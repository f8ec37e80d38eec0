"""Our muscle law and reflex on MuJoCo's tendons (io/mjcf_hill.py): the callback's law
against the model's own `{name}.tension` output, its generalized force against finite
differences of MuJoCo's tendon lengths, MuJoCo's operating point against ours, and the
forced BDFT gain of the muscled arm against our harmonic balance of the same model."""
from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from pilotbdft.analysis.operating import operating_point  # noqa: E402
from pilotbdft.io.mjcf import to_mjcf  # noqa: E402
from pilotbdft.io.mjcf_hill import (ForcedRun, HillTendons, ReflexSetting, hill_forced_response,  # noqa: E402
                                    hill_mjcf, operating_lengths)
from pilotbdft.physiology.hill import VMAX  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402

A0 = 0.05


@pytest.fixture(scope="module")
def ours():
    """Our muscled arm with the pivot closed exactly (MuJoCo's hinge is exact), and its
    operating point at a0 = 0.05 for every muscle."""
    pm = build_pilot_model(soft_pivot=False)
    eq = pm.equations()
    op = operating_point(pm, eq.param_vector({"a0": np.full(len(pm.muscles), A0)}))
    return pm, eq, op


def test_callback_export_has_tendons_and_no_actuators(ours):
    """muscles="callback": 16 tendons in our muscle order, carrying (f0, l_norm, vmax) as
    the model uses them, no actuator and no keyframe; the MuJoCo-muscle export keeps its
    actuators, on which the callback refuses to act; an unknown muscles option is refused."""
    pm = ours[0]
    m = mujoco.MjModel.from_xml_string(hill_mjcf(pm.params))
    assert m.nu == 0 and m.nkey == 0 and m.ntendon == len(pm.muscles)
    assert [m.tendon(i).name for i in range(m.ntendon)] == [mu["label"] for mu in pm.muscles]
    expected = [[mu["muscle"].f0, mu["l_norm"], VMAX] for mu in pm.muscles]
    np.testing.assert_allclose(m.tendon_user[:, :3], expected, rtol=1e-9)
    actuated = mujoco.MjModel.from_xml_string(to_mjcf(pm.params, muscles=True, joints="ball"))
    assert actuated.nu == len(pm.muscles)
    with pytest.raises(ValueError, match="actuators"):     # the law would act twice
        HillTendons(actuated, ReflexSetting(A0))
    with pytest.raises(ValueError, match="muscles"):
        to_mjcf(pm.params, muscles="opensim")


@pytest.mark.parametrize("kp, kv", [(0.0, 0.0), (8.0, 0.3)])
def test_tension_law_is_the_models_tension_output(ours, kp, kv):
    """At perturbed states of our model (lengths off the operating point by ~1 %, the
    bodies moving), the callback's tension at our muscle lengths |q| and lengthening
    speeds q.q'/|q| (q' from our rate function: the PE state integrates v_rel) equals the
    model's `{name}.tension` output to rounding. kp = 8 drives some activations into the
    clip at 0 and 1; kv the speed term."""
    pm, eq, op = ours
    rng = np.random.default_rng(3)
    p = eq.param_vector({"kp": kp, "kv": kv, "a0": np.full(len(pm.muscles), A0)})
    p[eq.param_slices["l_op"]] = op.l_op
    f = eq.function()
    out, names, _ = eq.output_function([f"{mu['name']}.tension" for mu in pm.muscles])
    u = np.zeros(eq.u.numel())
    m = mujoco.MjModel.from_xml_string(hill_mjcf(pm.params))
    hill = HillTendons(m, ReflexSetting(A0, op.l_op, kp=kp, kv=kv))
    clipped = 0
    for _ in range(3):
        x = op.x * (1 + 0.01 * rng.standard_normal(op.x.size)) + 0.05 * rng.standard_normal(op.x.size)
        xdot = np.array(f(0.0, x, u, p)).ravel()
        q = [x[eq.state_slices[mu["PE"].name]] for mu in pm.muscles]
        qd = [xdot[eq.state_slices[mu["PE"].name]] for mu in pm.muscles]
        lengths = np.array([np.linalg.norm(v) for v in q])
        speeds = np.array([v @ w / np.linalg.norm(v) for v, w in zip(q, qd)])
        assert np.ptp(speeds) > 0.01 * VMAX                      # the f2 term is exercised
        a = A0 + kp * (lengths - op.l_op) / hill.l_norm + kv * speeds / VMAX
        clipped += np.sum((a < 0) | (a > 1))
        expected = np.array(out(0.0, x, u, p)).ravel()
        np.testing.assert_allclose(hill.tensions(lengths, speeds), expected, rtol=1e-12, atol=1e-10)
    assert kp == 0 or clipped > 0


def test_generalized_force_is_minus_tension_times_length_gradient(ours):
    """The callback's qfrc_passive equals -sum_i T_i(L, L') dL_i/dq, with dL/dq and L' =
    dL/dq . qvel from central differences of MuJoCo's tendon lengths (mj_integratePos,
    h = 1e-6: error ~ h^2 ~ 1e-12 relative), not from ten_J or ten_velocity: the sign
    convention (tension pulls, lengthening is positive) and the sparse Jacobian."""
    pm = ours[0]
    m = mujoco.MjModel.from_xml_string(hill_mjcf(pm.params))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    hill = HillTendons(m, ReflexSetting(A0, kp=2.0, kv=0.2))
    qpos = m.qpos0.copy()
    mujoco.mj_integratePos(m, qpos, 0.2 * rng.standard_normal(m.nv), 1.0)
    qvel = rng.standard_normal(m.nv)

    def lengths(qp):
        d.qpos[:] = qp
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        return d.ten_length.copy()

    h = 1e-6

    def derivative(direction):
        qp, qm = qpos.copy(), qpos.copy()
        mujoco.mj_integratePos(m, qp, direction, h)
        mujoco.mj_integratePos(m, qm, direction, -h)
        return (lengths(qp) - lengths(qm)) / (2 * h)
    J = np.column_stack([derivative(e) for e in np.eye(m.nv)])
    T = hill.tensions(lengths(qpos), derivative(qvel))
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    d.qfrc_passive[:] = 0.0
    hill(m, d)
    expected = -J.T @ T
    np.testing.assert_allclose(d.qfrc_passive, expected, atol=1e-7 * np.max(np.abs(expected)))


def test_operating_point_matches_ours(ours):
    """MuJoCo settled with a = a0 (our law and joint law as callbacks) reaches our
    operating point: the tendon lengths equal our l_op. What separates them is the grip
    weld's static violation (MuJoCo's `efc_pos`): the loop closure moves by that much and
    the attachment points by no more than a few times it. Bound: 10 efc_pos + 1e-9 m (our
    Newton's residual). The slowest unforced mode decays in the 6 s settle to far less."""
    pm, eq, op = ours
    m = mujoco.MjModel.from_xml_string(hill_mjcf(pm.params))
    lengths, speed, d = operating_lengths(m, A0, settle=6.0)
    assert speed < 1e-7
    bound = 10 * np.max(np.abs(d.efc_pos)) + 1e-9
    np.testing.assert_allclose(lengths, op.l_op, atol=bound)
    # resolving power: the sag that a0 holds moves the lengths far more than the bound
    reference = HillTendons(m, ReflexSetting(A0)).l_op
    assert np.max(np.abs(reference - op.l_op)) > 100 * bound


@pytest.mark.slow
def test_forced_gain_matches_our_harmonic_balance(ours):
    """BDFT of the muscled arm, kp = 0.5, a0 = 0.05 for every muscle, 0.2 m/s^2 lateral at
    0.8, 2 and 8 Hz: MuJoCo (RK4, 0.5 ms, weld time constant = the step, our joint law,
    muscle law and reflex as callbacks, l_op our operating point) against our harmonic
    balance of the same model (`SweepRunner`, pivot closed exactly), within the issue's
    goal of 1e-4 in gain (relative) and 1e-4 rad in phase. Error budget of the MuJoCo side:
    the grip weld's residual compliance ~ tc^2 (2e-6 here: a second run at 2 tc moves the
    gain by 4x that), the transient left after 6 s (a 10 s run moves the gain by < 1.1e-7),
    RK4 ~ (w dt)^4 / 120 < 1e-9 and the fit on whole cycles (exact for a periodic signal
    up to its 3rd harmonic); ours is converged to ~1e-7 (harmonic balance against tight
    marching). The sum is ~30x inside the goal."""
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    pm = ours[0]
    freqs = [0.8, 2.0, 8.0]
    setting = Setting(kp=0.5, kv=0.0, alpha=1.0, amplitude=0.2)
    a0 = np.full(len(pm.muscles), A0)
    runner = SweepRunner(pm)
    ds = runner.run(setting, freqs, a0)
    assert bool(ds["converged"].values.all())
    l_op = runner.param_vector(setting, a0)[runner.eq.param_slices["l_op"]]
    gain, phase, _ = hill_forced_response(hill_mjcf(pm.params, timestep=5e-4),
                                          ReflexSetting(A0, l_op, kp=0.5), freqs,
                                          ForcedRun(amplitude=0.2, duration=6.0, settle=6.0))
    np.testing.assert_array_less(np.abs(gain / ds["gain"].values - 1), 1e-4)
    np.testing.assert_array_less(np.abs(phase - ds["phase"].values), np.degrees(1e-4))
