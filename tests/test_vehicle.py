"""Vehicle models: the specific-force output against a hand derivation from rigid-body
kinematics, the reference file's numbers, and the three file formats."""
import numpy as np
import pytest

from pilotbdft.vehicle import (VehicleError, load_vehicle, rotorcraft_roll, save_statespace,
                               vehicle_from_parameters)

G = 9.80665


@pytest.fixture(scope="module")
def example():
    return load_vehicle()


def _rot_x(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])   # body -> inertial, roll about x


def test_specific_force_against_rigid_body_kinematics(example):
    """Accelerometer at r = (0, y_s, -h) (body axes, z down) on a body rolling by phi with
    rate p and acceleration pdot, CG acceleration a_G (inertial): f = R^T (a_P - g),
    a_P = a_G + R (pdot x r + p x (p x r)). Compare with the linear model at small states."""
    pars = dict(example.parameters, seat_height=0.8, seat_lateral=0.4)
    sys = vehicle_from_parameters(pars).sys
    x = np.array([0.02, 0.01, 1e-3, 2e-4]) * 1e-2      # v, p, phi, b (small)
    xdot = np.asarray(sys.A) @ x
    vdot, pdot = xdot[0], xdot[1]
    phi, p = x[2], x[1]
    R = _rot_x(phi)
    g_I = np.array([0, 0, G])
    # body-axis kinematic acceleration of the CG in hover: (0, vdot, 0) (+ p x V terms ~ 0)
    # note vdot includes the gravity component Y_phi phi ~ g phi: the aerodynamic part is
    # vdot - g cos(theta) phi; rebuild a_G in the inertial frame from the body components
    aG_body = np.array([0.0, vdot, 0.0])
    r = np.array([0.0, 0.4, -0.8])
    w, wd = np.array([p, 0, 0]), np.array([pdot, 0, 0])
    aP_body = aG_body + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    # Y_phi (9.7712) is g cos(theta_trim): use the same gravity so the bank term cancels
    g_eff = pars["Y_phi"]
    f_body = aP_body - R.T @ np.array([0, 0, g_eff])
    f_lat = f_body[1]
    f_up = -(f_body[2] + g_eff)                      # trim 1 g removed, +up
    y = np.asarray(sys.C) @ x
    # linear model vs exact kinematics: differences are second order in the small states
    # (p^2 r is 4e-9 here against f ~ 2e-4)
    assert abs(y[0] - f_lat) < 1e-4 * abs(f_lat) and abs(y[1] - f_up) < 1e-4 * abs(f_up)


def test_steady_bank_gives_no_side_force_but_inertial_acceleration_would(example):
    sys = example.sys
    bank = np.array([0.0, 0.0, 0.05, 0.0])             # phi only
    assert abs((np.asarray(sys.C) @ bank)[0]) < 1e-12
    # the inertial acceleration v' of the same state carries g phi
    assert abs((np.asarray(sys.A) @ bank)[0] - example.parameters["Y_phi"] * 0.05) < 1e-12


def test_stick_right_rolls_right_and_pushes_a_high_seat_right(example):
    """Sign convention: positive stick angle (grip right) -> p > 0 -> a seat above the roll
    axis is pushed right (f_lat > 0) at first."""
    import control
    v = example.with_parameters(seat_height=1.0)
    t = np.linspace(0, 0.05, 51)
    resp = control.forced_response(control.ss(v.sys.A, v.sys.B, np.eye(4), np.zeros((4, 1))),
                                   t, np.ones_like(t))
    assert resp.outputs[1, -1] > 0                      # roll rate
    f = control.forced_response(v.sys, t, np.ones_like(t)).outputs[0]
    assert f[5] > 0


def test_reference_numbers(example):
    """Reference file section 2: body-flap mode 2.0 Hz, zeta 0.55; |f_y| per unit delta at
    2 Hz: 0.17 / 1.54 / 2.92 m/s^2 for h = 0 / 0.5 / 1.0 m."""
    lam = np.linalg.eigvals(np.asarray(example.sys.A))
    fast = lam[np.argmax(np.abs(lam))]
    assert abs(abs(fast) / (2 * np.pi) - 2.01) < 0.01
    assert abs(-fast.real / abs(fast) - 0.55) < 0.01
    for h, ref in ((0.0, 0.17), (0.5, 1.54), (1.0, 2.92)):
        H = example.with_parameters(seat_height=h).freqresp([2.0])[0, 0] / example.gearing
        assert abs(abs(H) - ref) < 0.006
    assert abs(example.gearing - 1.5902 * 0.5 / 0.0254) < 1e-9


def test_file_formats_agree(example, tmp_path):
    f = [0.5, 2.0, 5.0]
    ref = example.freqresp(f)
    sys = example.sys
    path = save_statespace(sys, tmp_path / "v.mat", meta={"gearing": example.gearing})
    back = load_vehicle(path)
    np.testing.assert_allclose(back.freqresp(f), ref, rtol=1e-10)
    assert back.gearing == example.gearing
    import control
    tf = control.ss2tf(sys[0, 0])
    num, den = np.squeeze(tf.num[0][0]), np.squeeze(tf.den[0][0])
    toml = tmp_path / "tf.toml"
    toml.write_text('kind = "transfer_function"\n[parameters]\n'
                    f'num = {{ value = {list(map(float, num))}, unit = "(m/s^2)/rad", source = "test" }}\n'
                    f'den = {{ value = {list(map(float, den))}, unit = "1", source = "test" }}\n')
    np.testing.assert_allclose(load_vehicle(toml).freqresp(f)[0], ref[0], rtol=1e-8)
    zpk = tmp_path / "zpk.toml"
    z, p = np.roots(num), np.roots(den)
    fmt = lambda v: "[" + ", ".join(f"[{float(x.real)!r}, {float(x.imag)!r}]" for x in v) + "]"
    zpk.write_text('kind = "transfer_function"\n[parameters]\n'
                   f'zeros = {{ value = {fmt(z)}, unit = "rad/s", source = "test" }}\n'
                   f'poles = {{ value = {fmt(p)}, unit = "rad/s", source = "test" }}\n'
                   f'gain = {{ value = {float(num[np.nonzero(num)[0][0]])!r}, unit = "(m/s^2)/rad", source = "test" }}\n')
    np.testing.assert_allclose(load_vehicle(zpk).freqresp(f)[0], ref[0], rtol=1e-6)


def test_bad_files_give_clear_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "rotorcraft_roll"\n[parameters]\nL_p = { value = -11.6, unit = "rad/s", source = "x" }\n')
    with pytest.raises(VehicleError, match="L_p.*1/s"):
        load_vehicle(bad)
    with pytest.raises(VehicleError, match="not found"):
        load_vehicle(tmp_path / "none.toml")
    nosrc = tmp_path / "nosrc.toml"
    nosrc.write_text('kind = "transfer_function"\n[parameters]\nnum = { value = [1.0], unit = "(m/s^2)/rad" }\n')
    with pytest.raises(VehicleError, match="source"):
        load_vehicle(nosrc)
