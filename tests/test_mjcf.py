"""MJCF export (io/mjcf.py): the exported model loads in MuJoCo with the same masses and
joints, and MuJoCo's forced response (a second engine and formalism) agrees with our
linearised BDFT of the same passive model within bounds set by the physics of the
differences: RK4's error and the weld's compliance (the zero-order hold of the forcing over
a step is compensated by the rollout)."""
from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from pilotbdft.analysis.equilibrium import settle  # noqa: E402
from pilotbdft.analysis.linear.modal import linear_bdft  # noqa: E402
from pilotbdft.io.mjcf import STICK_JOINT, to_mjcf  # noqa: E402
from pilotbdft.io.mjcf_passive import mujoco_forced_response  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402
from pilotbdft.pilot.params import load_pilot  # noqa: E402

DT = 1e-3


def _ours(with_pilot, gravity, freqs):
    """Linear BDFT of our passive model with the pivot closed exactly (MuJoCo's hinge is
    exact) at its static equilibrium."""
    pm = build_pilot_model(with_pilot=with_pilot, muscles=False, soft_pivot=False, gravity=gravity)
    eq = pm.equations()
    pv = eq.param_vector({})
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    return linear_bdft(eq, x_eq, pv, freqs)


def test_export_loads_with_the_same_bodies_and_joints():
    p = load_pilot()
    m = mujoco.MjModel.from_xml_string(to_mjcf(p))
    assert m.nq == 10 and m.njnt == 10          # 3 x 3 hinges + the stick hinge
    assert m.neq == 1                            # the weld closing the loop at the grip
    total = sum(b.mass for b in p.bodies.values())
    assert m.body_mass.sum() == pytest.approx(total, rel=1e-9)
    stick = m.joint(STICK_JOINT)
    assert stick.stiffness[0] == pytest.approx(p.stick.spring)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    # the reference posture closes the loop: wrist point of the arm on the stick's grip
    grip = d.xpos[m.body("stick").id] + d.xmat[m.body("stick").id].reshape(3, 3) @ p.stick.grip_in_stick
    assert np.allclose(d.xpos[m.body("wrist_link").id], grip, atol=1e-9)


def test_bare_stick_gain_matches():
    """The bare stick is one hinge in both engines. RK4 at 1 ms errs by O((w dt)^4). The
    control held over a step (sampled at its midpoint) has the fundamental
    sinc(w dt / 2) A = (1 - (w dt)^2 / 24) A, which the rollout divides out: bound
    (w dt)^4 + 1e-6 relative (the 1e-6 for the nonlinear stick at 1e-3 m/s^2 against the
    linear BDFT), 0.01 deg. At 8 Hz that is 15x below the uncompensated hold's 1.05e-4."""
    f = np.array([0.8, 2.5, 8.0])
    gain, phase = _ours(False, True, f)
    g, ph, _ = mujoco_forced_response(to_mjcf(with_pilot=False, integrator="RK4", timestep=DT),
                                      f, 1e-3, duration=12.0)
    bound = (2 * np.pi * f * DT) ** 4 + 1e-6
    assert np.all(np.abs(g / gain - 1) < bound)
    assert np.all(np.abs(ph - phase) < 0.01)


def test_passive_arm_gain_matches_without_gravity():
    """The passive arm + stick without gravity (posture at rest, where three hinges and our
    quaternion spring agree to first order). MuJoCo's weld (time constant tau = 2 dt)
    behaves like a spring at ~1/tau: its compliance changes the response by ~(w tau)^2,
    1e-3 at 2.5 Hz; phase bound: that in radians, in deg. (With gravity the arm sags
    ~0.1-0.3 rad and the two spring laws differ at second order: ~0.6 % in the gain, not
    tested here; see the module docstring.)"""
    f = np.array([0.8, 2.5])
    gain, phase = _ours(True, False, f)
    g, ph, _ = mujoco_forced_response(to_mjcf(integrator="RK4", timestep=DT, gravity=False),
                                      f, 1e-3, duration=12.0)
    bound = (2 * np.pi * f * 2 * DT) ** 2
    assert np.all(np.abs(g / gain - 1) < bound)
    assert np.all(np.abs(ph - phase) < np.degrees(bound))


def test_cli_export_mjcf(tmp_path):
    """`pilotbdft model export --format mjcf --out FILE` writes a file MuJoCo loads; a wrong
    suffix is one error line, exit 2."""
    import subprocess
    import sys
    out = tmp_path / "pilot.xml"
    r = subprocess.run([sys.executable, "-m", "pilotbdft", "model", "export", "--format", "mjcf",
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert mujoco.MjModel.from_xml_path(str(out)).nq == 10
    bad = subprocess.run([sys.executable, "-m", "pilotbdft", "model", "export", "--format", "mjcf",
                          "--out", str(tmp_path / "pilot.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("pilotbdft: error:")
    assert "Traceback" not in bad.stderr


# --------------------------------------------------------------- muscles as MuJoCo tendons
def _with_muscles(p, a0=0.05):
    m = mujoco.MjModel.from_xml_string(to_mjcf(p, muscles=True, a0=a0))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    return m, d


def test_muscle_tendons_have_our_lengths_and_moment_arms():
    """MuJoCo's tendon lengths and Jacobians (its own kinematics) at the rest pose equal our
    reference lengths and |r x u| moment arms (pilot.kinematics): the same lines of action.
    Three orthogonal hinges at a joint centre: |r x u| = |dl/dq| over the three."""
    from pilotbdft.pilot.kinematics import moment_arms, muscle_geometry_at_reference
    p = load_pilot()
    m, d = _with_muscles(p)
    muscles = p.enabled_muscles
    assert m.ntendon == m.nu == len(muscles) == 16
    lengths = {g.label: g.length for g in muscle_geometry_at_reference(p)}
    J = np.zeros((m.ntendon, m.nv))
    mujoco.mju_sparse2dense(J, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    dofs = {}
    for j in range(m.njnt):
        dofs.setdefault(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j).split("_")[0],
                        []).append(m.jnt_dofadr[j])
    for i, mu in enumerate(muscles):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, i) == mu.label
        assert d.ten_length[i] == pytest.approx(lengths[mu.label], abs=1e-9)
        spanned = moment_arms(p, mu)
        for joint in ("shoulder", "elbow", "wrist"):
            assert np.linalg.norm(J[i, dofs[joint]]) == pytest.approx(spanned.get(joint, 0.0), abs=1e-9)


def test_muscle_actuators_are_normalised_at_the_reference_length():
    """At the rest pose every tendon is at our l_norm, so MuJoCo's normalised length is 1
    (peak of its force-length curve, passive force 0) and its force is -a0 f0 exactly; a
    wrong L0 or tendon slack in the export would change it."""
    p = load_pilot()
    a0 = np.linspace(0.02, 0.3, 16)
    m, d = _with_muscles(p, a0)
    f0 = np.array([mu.f0 for mu in p.enabled_muscles])
    np.testing.assert_allclose(d.act, a0, rtol=1e-9)   # written with 10 significant digits
    np.testing.assert_allclose(d.actuator_force, -a0 * f0, rtol=1e-9)


def test_cli_export_mjcf_muscles_and_passive(tmp_path):
    import subprocess
    import sys
    run = lambda *a: subprocess.run([sys.executable, "-m", "pilotbdft", "model", "export",
                                     "--format", "mjcf", *a], capture_output=True, text=True)
    r = run("--a0", "0.1", "--out", str(tmp_path / "m.xml"))
    assert r.returncode == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml"))
    assert m.nu == 16 and np.allclose(m.key_ctrl[0], 0.1)
    r = run("--no-muscles", "--out", str(tmp_path / "p.xml"))
    assert r.returncode == 0 and mujoco.MjModel.from_xml_path(str(tmp_path / "p.xml")).nu == 0
    bad = run("--a0", "1.5")
    assert bad.returncode == 2 and bad.stderr.startswith("pilotbdft: error: --a0 1.5")
    r = run("--z-up", "--out", str(tmp_path / "z.xml"))
    assert r.returncode == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "z.xml"))
    assert m.opt.gravity[2] < 0 and m.opt.gravity[1] == 0 and "z up" in (tmp_path / "z.xml").read_text()


def test_muscled_rollout_keeps_its_muscles_on():
    """The muscled export holds its activations in keyframe "a0": the forced rollout must
    start from that keyframe and hold those controls (before, a plain reset and a control
    spec without CTRL ran it with every muscle off, so it matched the passive arm). At
    a0 = 0.2 the muscles' stiffness must move the stick gain by more than 1 % from the
    passive export's, and their force must hold the activations as controls throughout."""
    import mujoco
    f = np.array([2.0])
    xml = to_mjcf(integrator="RK4", timestep=DT, gravity=False, muscles=True, a0=0.2)
    g_m, _, _ = mujoco_forced_response(xml, f, 1e-3, duration=6.0, settle=2.0)
    g_p, _, _ = mujoco_forced_response(to_mjcf(integrator="RK4", timestep=DT, gravity=False),
                                       f, 1e-3, duration=6.0, settle=2.0)
    assert abs(g_m[0] / g_p[0] - 1) > 0.01
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.nkey == 1 and np.allclose(model.key_ctrl[0], 0.2)


# --------------------------------------------------------------- z up (MuJoCo's convention)
def test_z_up_export_is_the_y_up_arm_rotated():
    """The z-up file is the same arm seen in world axes rotated by Z_UP: at the keyframe the
    joint-space mass matrix, the gravity + passive bias forces and the tendon lengths are
    those of the y-up file (joint coordinates are relative, so they must not change), every
    body's world position is Z_UP times its y-up one, and gravity points along -z."""
    from pilotbdft.io.mjcf import Z_UP
    out = []
    for z_up in (False, True):
        m = mujoco.MjModel.from_xml_string(to_mjcf(muscles=True, a0=0.1, z_up=z_up))
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[:] += 0.05                                    # off the rest pose as well
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        pos = {n: d.xpos[m.body(n).id].copy() for n in ("humerus", "forearm", "wrist_link", "stick")}
        out.append((m, M, d.qfrc_bias.copy(), d.ten_length.copy(), d.actuator_force.copy(), pos))
    (my, My, by, ly, fy, py), (mz, Mz, bz, lz, fz, pz) = out
    np.testing.assert_allclose(mz.opt.gravity, [0, 0, -np.linalg.norm(my.opt.gravity)], atol=1e-12)
    np.testing.assert_allclose(Mz, My, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bz, by, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(lz, ly, rtol=1e-12)
    np.testing.assert_allclose(fz, fy, rtol=1e-9)
    for name in py:
        np.testing.assert_allclose(pz[name], Z_UP @ py[name], atol=1e-12)


def test_z_up_export_has_the_same_forced_response():
    """Forced along the airframe's lateral axis (rotated into world axes by the rollout and by
    the passive-callback runs), the z-up export's stick gain and phase are the y-up one's."""
    from pilotbdft.io.mjcf_passive import anchor_mjcf, ball_forced_response
    f = np.array([2.0, 5.0])
    kw = dict(integrator="RK4", timestep=2e-3, muscles=True, a0=0.05)
    gy, py, _ = mujoco_forced_response(to_mjcf(**kw), f, 1.0, duration=1.5, settle=0.5)
    gz, pz, _ = mujoco_forced_response(to_mjcf(z_up=True, **kw), f, 1.0, duration=1.5, settle=0.5)
    np.testing.assert_allclose(gz, gy, rtol=1e-8)
    np.testing.assert_allclose(pz, py, atol=1e-6)
    xml, xml_z = anchor_mjcf(timestep=2e-3), anchor_mjcf(timestep=2e-3, z_up=True)
    gb, pb, _ = ball_forced_response(xml, f[:1], 1.0, duration=1.0, settle=0.2)
    gbz, pbz, _ = ball_forced_response(xml_z, f[:1], 1.0, duration=1.0, settle=0.2)
    np.testing.assert_allclose(gbz, gb, rtol=1e-8)


def test_an_unstable_rollout_logs_its_warning_and_writes_no_file(tmp_path, monkeypatch, caplog):
    """A time step far beyond the bare stick's stability limit: MuJoCo warns (NaN in qacc).
    The warning reaches the log, not MUJOCO_LOG.TXT in the working directory (where MuJoCo
    writes it by default), and MuJoCo's previous handler is back afterwards."""
    from pilotbdft.io.mjcf_passive import stick_rollout
    from pilotbdft.io.mjcf_passive import ForcedRun
    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()
    xml = to_mjcf(with_pilot=False, timestep=5.0)   # the stick's period is ~0.4 s
    with caplog.at_level("WARNING"):
        stick_rollout(xml, [2.0], ForcedRun(duration=50.0, settle=10.0), threads=1)
    assert "MuJoCo:" in caplog.text and "unstable" in caplog.text, caplog.text
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is before
