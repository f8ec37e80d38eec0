"""BDFT analysis: harmonic fit and spectrum on synthetic signals, forced sweeps against
the frequency response of the model's own linearisation and against the closed-form
second-order response of the bare stick, steady-state detection, frequency parsing and
sweep resumption."""
from __future__ import annotations


import casadi as ca
import numpy as np
import pytest

import pilotbdft.analysis.steady.sweep as sweep_mod
from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.steady.marching import fit_harmonic, parse_freqs, spectrum
from pilotbdft.analysis.steady.sweep import Setting, SweepIO, SweepOptions, SweepRunner
from pilotbdft.bondgraph import simulate
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot, with_overrides

N_PER_CYCLE, CYCLES = 64, 4            # the grid steady_states hands to fit_harmonic
TAU = np.arange(1, N_PER_CYCLE * CYCLES + 1) / N_PER_CYCLE


def _wrap_deg(d):
    return (np.asarray(d) + 180.0) % 360.0 - 180.0


# ----------------------------------------------------------------------------- fitting


def _synthetic(G=0.7, phi=0.6, c=0.25, h2=0.2, h3=0.1, sub=0.3, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    w = 2 * np.pi
    y = (c + G * np.sin(w * TAU + phi) + h2 * np.sin(2 * w * TAU + 1.1)
         + h3 * np.cos(3 * w * TAU - 0.4) + sub * np.sin(0.5 * w * TAU + 0.3))
    return y + noise * rng.standard_normal(TAU.size)


def test_fit_harmonic_exact_without_noise():
    """Over an integer number of cycles on a uniform grid, sin/cos at orders 0.5, 2, 3
    are exactly orthogonal to the constant and to order 1: the fit is exact."""
    G, phi, amp = 0.7, 0.6, 2.0
    y = _synthetic(G, phi)
    h = fit_harmonic(TAU, y, amplitude=amp)
    assert h.gain == pytest.approx(G / amp, rel=1e-13)
    assert h.phase_deg == pytest.approx(np.degrees(phi), abs=1e-11)
    assert h.offset == pytest.approx(0.25, abs=1e-13)
    # what is left is exactly the other components: rms^2 = sum of squared amplitudes / 2
    other = 0.5 * (0.2 ** 2 + 0.1 ** 2 + 0.3 ** 2)
    assert h.residual_rms == pytest.approx(np.sqrt(other), rel=1e-12)
    assert h.outside_share == pytest.approx(other / (other + 0.5 * G ** 2), rel=1e-12)


@pytest.mark.parametrize("phi", [-2.9, -1.0, 0.0, 1.5, 3.0])
def test_fit_harmonic_with_noise(phi):
    """With white noise sigma on n = 256 samples, the least-squares cos/sin coefficients
    have standard deviation sigma sqrt(2/n) = 0.088 sigma. sigma = 0.02 and G = 0.7 give
    1.8e-3 absolute, i.e. 0.25 % of G and 0.14 deg; the bounds are 4 standard deviations."""
    G, sigma = 0.7, 0.02
    sd = sigma * np.sqrt(2 / TAU.size)
    for seed in range(5):
        h = fit_harmonic(TAU, _synthetic(G, phi, noise=sigma, seed=seed))
        assert abs(h.gain - G) < 4 * sd
        assert abs(_wrap_deg(h.phase_deg - np.degrees(phi))) < np.degrees(4 * sd / G)
        assert abs(h.offset - 0.25) < 4 * sigma / np.sqrt(TAU.size)


def test_spectrum_orders():
    orders, amp = spectrum(_synthetic(G=0.7), CYCLES)
    assert orders[1] == 0.25 and orders.size == TAU.size // 2 + 1
    expect = {0.5: 0.3, 1.0: 0.7, 2.0: 0.2, 3.0: 0.1}
    for o, a in expect.items():
        k = int(np.argmin(np.abs(orders - o)))
        assert orders[k] == o
        assert amp[k] == pytest.approx(a, rel=1e-12)
    rest = np.delete(amp, [int(o * CYCLES) for o in expect])
    assert np.max(rest) < 1e-13          # offset removed, nothing leaks elsewhere


def test_spectrum_nyquist_bin():
    """(Found in this session: the Nyquist bin of an even window was doubled; fixed.)"""
    y = 0.5 * np.cos(np.pi * np.arange(TAU.size))       # order 32 = Nyquist
    orders, amp = spectrum(y, CYCLES)
    assert orders[-1] == N_PER_CYCLE / 2
    assert amp[-1] == pytest.approx(0.5, rel=1e-12)


# ------------------------------------------------------------------------ parse_freqs


def test_parse_freqs_ranges_and_lists():
    f = parse_freqs("0.8:8:5")
    assert f.size == 5 and f[0] == pytest.approx(0.8) and f[-1] == pytest.approx(8.0)
    assert np.allclose(f[1:] / f[:-1], 10 ** 0.25)        # log-spaced: constant ratio
    assert np.array_equal(parse_freqs(" 1, 2.5 ,3 "), [1.0, 2.5, 3.0])
    assert np.array_equal(parse_freqs("2"), [2.0])
    assert np.array_equal(parse_freqs("2:5:1"), [2.0])


@pytest.mark.parametrize("spec", ["0:8:5", "-1:8:5", "1:-8:5", "1,0", "1,-2", "", "  ",
                                  ",", "1:8:0", "1:8:-3", "1:8:2.5", "a,b", "1:8", "1:2:3:4",
                                  "x:8:5", "nan", "inf", "8:1:5"])
def test_parse_freqs_errors(spec):
    with pytest.raises(ValueError, match="bad frequency list"):
        parse_freqs(spec)


# ------------------------------------------------------------------ the pilot, linearised
A0_LIN = np.full(16, 0.05)
SET_LIN = Setting(kp=0.0, kv=0.0, alpha=1.0, amplitude=0.01)


@pytest.fixture(scope="module")
def pilot_linear():
    """The pilot at kp = kv = 0, a0 = 0.05: runner, equilibrium, and G(f) of the model's
    own linearisation there.

    A = dxdot/dx, B = dxdot/du_lateral at the static equilibrium, G = C (jwI - A)^-1 B
    with C picking the stick angle. A is singular (about 90 zero eigenvalues: the work
    integrators, COM positions, quaternion norms and every coordinate made redundant by
    the closed loop and the muscles' integrated AB states have rates that do not depend
    on themselves), but jwI - A is regular for w != 0 unless jw is an eigenvalue: the
    zero eigenvalues only matter at w = 0, so a direct solve is exact here (its residual
    is checked)."""
    pm = build_pilot_model()
    eq = pm.equations()
    runner = SweepRunner(pm)
    pv = runner.param_vector(SET_LIN, A0_LIN)
    x_eq, rate = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)))
    u0 = np.zeros(eq.u.numel())
    A = np.array(ca.Function("A", [eq.x, eq.u, eq.p], [ca.jacobian(eq.xdot, eq.x)])(x_eq, u0, pv))
    Bu = np.array(ca.Function("B", [eq.x, eq.u, eq.p], [ca.jacobian(eq.xdot, eq.u)])(x_eq, u0, pv))
    B = Bu[:, eq.input_slices["airframe_accel"].start + 2]    # lateral component
    i = eq.state_slices[pm.stick_state].start

    def G(freqs):
        out = []
        for f in freqs:
            M = 1j * 2 * np.pi * f * np.eye(eq.nx) - A
            xs = np.linalg.solve(M, B)
            assert np.linalg.norm(M @ xs - B) < 1e-10 * np.linalg.norm(B)
            out.append(xs[i])
        return np.array(out)

    return dict(pm=pm, eq=eq, runner=runner, pv=pv, x_eq=x_eq, rate=rate, A=A, G=G)


def _compare(ds, G):
    gain_err = ds["gain"].values / np.abs(G) - 1
    phase_err = _wrap_deg(ds["phase"].values - np.degrees(np.angle(G)))
    return gain_err, phase_err


def test_small_amplitude_sweep_matches_linearisation(pilot_linear):
    """With kp = kv = 0 the activation is the constant a0 = 0.05, inside (0, 1): the clip
    is inactive (checked on a forced run below), and 0.01 m/s^2 keeps the rest linear."""
    L = pilot_linear
    pm, eq = L["pm"], L["eq"]
    assert L["rate"] < 1e-6
    ev = np.linalg.eigvals(L["A"])
    assert np.sum(np.abs(ev) < 1e-6) > 50 and np.max(ev.real) < 1e-6
    freqs = np.array([0.8, 1.5, 2.5, 4.0])    # 6 and 8 Hz: next test
    ds = L["runner"].run(SET_LIN, freqs, A0_LIN)
    assert ds["converged"].values.all()
    gain_err, phase_err = _compare(ds, L["G"](freqs))
    # measured: gain <= 0.007 %, phase <= 0.022 deg
    assert np.max(np.abs(gain_err)) < 0.01, gain_err
    assert np.max(np.abs(phase_err)) < 1.0, phase_err
    assert np.max(ds["outside_power_share"].values) < 1e-3     # linear: no harmonics
    # the clip is inactive along a forced response at the resonance
    ds_t = simulate(eq, 2.0, n_out=201, x0=L["x_eq"], params=L["pv"],
                    inputs={"airframe_accel": lambda t: ca.vertcat(0, 0, 0.01 * ca.sin(2 * ca.pi * 2.5 * t))},
                    outputs=["*.a"])
    acts = np.array([ds_t[f"{mu['name']}.a"].values for mu in pm.muscles])
    assert np.all((acts > 0) & (acts < 1)) and np.allclose(acts, 0.05, rtol=0, atol=1e-15)


def test_small_amplitude_6_8hz_with_tight_integration(pilot_linear):
    """At 6-8 Hz the response to 0.01 m/s^2 is 1e-5 rad on a 0.014 rad static offset: with
    CVODES at rtol 1e-9 / atol 1e-12 it settles in a few chunks and matches G."""
    L = pilot_linear
    runner = SweepRunner(L["pm"], SweepOptions(rtol=1e-9, atol=1e-12, max_cycles=80))
    freqs = [6.0, 8.0]
    ds = runner.run(SET_LIN, freqs, A0_LIN)
    assert ds["converged"].values.all()
    gain_err, phase_err = _compare(ds, L["G"](freqs))
    # measured: gain <= 0.005 %, phase <= 0.001 deg
    assert np.max(np.abs(gain_err)) < 0.01 and np.max(np.abs(phase_err)) < 1.0, (gain_err, phase_err)


def test_small_amplitude_high_frequency_converges(pilot_linear):
    """0.01 m/s^2 at 8 Hz: a 1e-5 rad response on a 0.014 rad static offset settles at the
    default tolerances, because the cycle integrator works on the scaled deviation from
    the equilibrium (it used to plateau at the integration error and never converge)."""
    L = pilot_linear
    runner = L["runner"]
    saved = runner.max_cycles
    runner.max_cycles = 40   # 5 s: the slowest mode (-3.4 +- 2.1 Hz j) decays by e^-17
    try:
        ds = runner.run(SET_LIN, [8.0], A0_LIN)
    finally:
        runner.max_cycles = saved
    assert bool(ds["converged"].values[0])
    # and what it converged to is the linearisation's G(8 Hz) (independent: a dense
    # complex solve), at the default tolerances' accuracy; a plateau at the integration
    # error would show as a gain error of order one
    gain_err, phase_err = _compare(ds, L["G"]([8.0]))
    assert abs(gain_err[0]) < 0.01 and abs(phase_err[0]) < 1.0, (gain_err, phase_err)


# ------------------------------------------------------------------- the bare stick


def _bare_closed_form(params, freqs):
    """J_p th'' + c th' + (k + k_g) th = -m h a(t): the hinge equation of the bare lever
    (lever + grip point mass) about the pivot, derived here from the data:
    J_p = I_xx(COM) + m (y_c^2 + z_c^2); a lateral (z) d'Alembert force -m a at the COM
    (0, h, 0) gives the moment (0, h, 0) x (0, 0, -m a) = -m h a about x; gravity along y
    gives V = -m g_y h cos(th), i.e. the stiffness k_g = m g_y h (< 0, the lever is
    inverted)."""
    st = params.stick
    m = st.lever_mass + st.grip_mass
    com, I = np.asarray(st.lever_com), np.asarray(st.lever_inertia)
    Jp = I[0, 0] + m * (com[1] ** 2 + com[2] ** 2)
    h = com[1]
    k = st.spring + params.gravity[1] * m * h
    w = 2 * np.pi * np.asarray(freqs)
    return -m * h / (k - Jp * w ** 2 + 1j * st.damping * w), np.sqrt(k / Jp) / (2 * np.pi)


def _bare_sweep(params, freqs, **kw):
    runner = SweepRunner(build_pilot_model(params, with_pilot=False), SweepOptions(**kw))
    # 0.1 m/s^2: at 1 m/s^2 the lightly damped resonance swings 0.33 rad (19 deg), where
    # the cos/sin of the lever's moment arms shift the gain by ~1 %; at 0.1 the swing is
    # 0.033 rad (error ~theta^2/8 ~ 1e-4). At 0.01 the 10 Hz response (6e-6 rad) sinks
    # into the default integrator tolerances (see the 8 Hz pilot test above).
    return runner.run(Setting(pilot=False, amplitude=0.1), freqs)


def test_bare_stick_matches_second_order_closed_form():
    params = load_pilot()
    _, fn = _bare_closed_form(params, [1.0])
    assert fn == pytest.approx(params.stick.natural_frequency_hz, rel=1e-12)
    freqs = np.array([0.5, 1.0, 2.0, fn, 3.0, 5.0, 10.0])
    G, _ = _bare_closed_form(params, freqs)
    ds = _bare_sweep(params, freqs)
    assert ds["converged"].values.all()
    gain_err = ds["gain"].values / np.abs(G) - 1
    phase_err = np.radians(_wrap_deg(ds["phase"].values - np.degrees(np.angle(G))))
    # measured: gain <= 0.01 %, phase <= 3e-5 rad; bound 0.5 % and 0.5 % of a radian
    assert np.max(np.abs(gain_err)) < 5e-3, gain_err
    assert np.max(np.abs(phase_err)) < 5e-3, phase_err
    # G -> -m h / k (phase 180 deg) at low f and j m h / (c w) (90 deg) at resonance
    k = int(np.argmin(np.abs(freqs - fn)))
    assert abs(_wrap_deg(ds["phase"].values[k] - 90.0)) < 2.0


def test_warm_up_builds_what_the_sweep_then_uses():
    """SweepRunner.warm_up builds the model-level functions (settling integrator, the
    Jacobian, native rates and Jacobian) that a sweep would otherwise build on its own
    thread: the sweep afterwards uses those very objects (no second build), and its
    result still matches the bare lever's closed form."""
    from pilotbdft.analysis.equilibrium import settle_tools
    params = load_pilot()
    runner = SweepRunner(build_pilot_model(params, with_pilot=False))
    runner.warm_up()
    eq = runner.eq
    # the Jacobian as native code (compiled on first need), or the VM's without it: kept;
    # the symbolic one is built only when its serialized form is not kept (steady.space)
    kept = eq.__dict__["_memo"]
    built = (settle_tools(eq), kept.get("jacobian"), kept["_native_rates"], kept["_native_jacobian"])
    ds = runner.run(Setting(pilot=False, amplitude=0.1), [1.0, 3.0])
    assert built[0] is settle_tools(eq) and built[1] is kept.get("jacobian")
    assert built[2] is kept["_native_rates"]
    assert built[3] is kept["_native_jacobian"]
    G, _ = _bare_closed_form(params, [1.0, 3.0])
    np.testing.assert_allclose(ds["gain"].values, np.abs(G), rtol=5e-3)


LIGHT_FREQS = np.array([1.0, 2.0, 3.0, 5.0])


@pytest.fixture(scope="module")
def light_and_default():
    base = load_pilot()
    light = with_overrides(base, {"stick": {"damping_ratio": base.stick.damping_ratio / 10}})
    # time marching: the cycle counts are what these tests check
    return (base, light, _bare_sweep(base, LIGHT_FREQS, solver="marching"),
            _bare_sweep(light, LIGHT_FREQS, solver="marching"))


def test_light_damping_needs_and_gets_more_cycles(light_and_default):
    base, light, ds0, ds1 = light_and_default
    assert light.stick.damping == pytest.approx(base.stick.damping / 10, rel=1e-12)
    used0, used1 = ds0["cycles_used"].values, ds1["cycles_used"].values
    assert np.all(used1 > used0) and np.all(used1 > 4), (used0, used1)
    assert ds1["converged"].values.all()
    G, _ = _bare_closed_form(light, LIGHT_FREQS)
    gain_err = ds1["gain"].values / np.abs(G) - 1
    phase_err = np.radians(_wrap_deg(ds1["phase"].values - np.degrees(np.angle(G))))
    assert np.max(np.abs(gain_err)) < 5e-3, gain_err
    assert np.max(np.abs(phase_err)) < 5e-3, phase_err


def test_light_damping_resonance_gain_within_half_percent():
    """At a lightly damped resonance the transient has the forcing frequency, so comparing
    two cycles only sees its decay over 2-3 cycles. (Found in this session: the sweep
    stopped after 52 cycles, converged = True, with the gain 0.91 % off; the detector now
    extrapolates the geometric tail of the cycle-to-cycle changes.)"""
    base = load_pilot()
    light = with_overrides(base, {"stick": {"damping_ratio": base.stick.damping_ratio / 10}})
    _, fn = _bare_closed_form(light, [1.0])
    G, _ = _bare_closed_form(light, [fn])
    ds = _bare_sweep(light, [fn])
    assert bool(ds["converged"].values[0])
    assert abs(ds["gain"].values[0] / abs(G[0]) - 1) < 5e-3


# ----------------------------------------------------------------------------- resume


def test_sweep_resumes_from_units(monkeypatch):
    """Units handed back through `done` are not recomputed; the units reported through
    `on_unit` are exactly those the dataset holds (bit for bit)."""
    pm = build_pilot_model(with_pilot=False)
    runner = SweepRunner(pm, SweepOptions(solver="marching"))   # the steady-state routine counted below
    asked = []
    real = sweep_mod.steady_states

    def counting(problem, freqs, *args, **kw):
        asked.append(list(freqs))
        return real(problem, freqs, *args, **kw)

    monkeypatch.setattr(sweep_mod, "steady_states", counting)
    s = Setting(pilot=False, amplitude=0.5)
    units = {}
    first = runner.run(s, [1.0, 2.0, 4.0, 2.0],
                       io=SweepIO(on_unit=lambda r, a, c=None: units.update({r["frequency_hz"]: (r, a)})))
    assert sorted(units) == [1.0, 2.0, 4.0]          # the repeated 2 Hz is computed once
    second = runner.run(s, [1.0, 2.0, 4.0, 3.0], io=SweepIO(done=units))
    assert asked == [[1.0, 2.0, 4.0], [3.0]]
    assert list(second["frequency"].values) == [1.0, 2.0, 3.0, 4.0]
    assert np.all(np.isfinite(second["gain"].values))
    old = second.sel(frequency=[1.0, 2.0, 4.0])
    for v in ("gain", "phase", "spectrum"):
        assert old[v].values.tobytes() == first[v].values.tobytes()
    # nothing new: nothing computed (not even the equilibrium)
    runner.run(s, [4.0, 1.0], io=SweepIO(done=units))
    assert len(asked) == 2
