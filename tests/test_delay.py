"""The reflex delay (issue 27, item 1): a(t) = clip(a0 + s(t - tau)), s = kp x + kv v.

Independent references:
* the Pade approximant against e^(-j w tau) (all-pass exactly; phase error of order
  (w tau)^(2n+1), the approximant's order of contact);
* a delayed oscillator x'' + 2 z w0 x' + w0^2 x + k x(t - tau) = a(t): its closed-form
  frequency response checks harmonic balance and the delay march separately, and with a
  cubic spring the two against each other;
* on the pilot (kp = 1.25, a0 = 0.05 for all 16 muscles, tau = the sourced latency):
  harmonic balance against the method-of-steps march (two formalisms, 1e-4 in gain); the
  Pade linear model against the exact-delay harmonic balance at small amplitude (1 %);
* tau = 0 builds the model of eq. (57) unchanged (same states, inputs and rates bit for bit).
"""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.compiled import cycle_integrator
from pilotbdft.analysis.operating import complete_params, operating_point
from pilotbdft.analysis.linear.modal import _feedback_states, linearize
from pilotbdft.analysis.steady.delay_march import DelayMarchOptions, delay_march, hermite
from pilotbdft.analysis.steady.marching import fit_harmonic
from pilotbdft.analysis.steady.periodic import PeriodicProblem
from pilotbdft.physiology.delay import DelayLine, pade_response, pade_state_space
from pilotbdft.pilot.assembly import ModelOptions, build_pilot_model
from pilotbdft.pilot.params import PilotDataError, reflex_latency

SETTING = {"a0": [0.05] * 16, "kp": 1.25}


# ------------------------------------------------------------------------------ Pade
def test_pade_is_all_pass_and_converges_at_its_order():
    """|P(jw)| = 1 (N(z) = D(-z)), and the phase error falls as (w tau)^(2n+1)."""
    tau, f = 0.025, np.array([0.5, 1.0, 2.0, 5.0, 10.0])
    exact = np.exp(-2j * np.pi * f * tau)
    for n in (2, 3, 4):
        h = pade_response(f, tau, n)
        assert np.allclose(np.abs(h), 1.0, atol=1e-12)
        # halving w tau divides the error by 2^(2n+1) (within 10 %; 2 and 4 Hz, above
        # round-off and well inside w tau < 1)
        e2, e4 = (abs(np.angle(pade_response([fk], tau, n)[0] / np.exp(-2j * np.pi * fk * tau)))
                  for fk in (2.0, 4.0))
        assert e2 / e4 == pytest.approx(0.5 ** (2 * n + 1), rel=0.1)
    # the stated accuracy of the default order 3 at the sourced 25 ms: < 0.02 deg to 10 Hz
    h3 = pade_response(f, tau, 3)
    assert np.degrees(np.max(np.abs(np.angle(h3 / exact)))) < 0.02


def test_pade_state_space_static_gain_is_one():
    A, B, C, D = pade_state_space(0.02, 3)
    assert C @ np.linalg.solve(-A, B) + D == pytest.approx(1.0, abs=1e-12)


def test_hermite_is_exact_on_cubics():
    t = np.linspace(0, 1, 7)
    y = lambda s: 2 * s ** 3 - s ** 2 + 0.5
    dy = lambda s: 6 * s ** 2 - 2 * s
    h = 0.3                                  # on [1, 1.3]
    got = hermite(y(1.0), y(1.3), dy(1.0), dy(1.3), h, t)
    assert np.allclose(got, y(1.0 + h * t), atol=1e-13)


# ------------------------------------------------------------------ data and options
def test_sourced_latency_is_a_few_tens_of_ms():
    assert 0.01 <= reflex_latency() <= 0.05


@pytest.mark.parametrize("text, problem", [
    ('[reflex]\nshort_latency = { value = 25.0, unit = "min", source = "x" }\n', "unit"),
    ('[sources]\nR1 = "a"\n[reflex]\nshort_latency = { value = 25.0, unit = "ms", source = "nowhere" }\n',
     "source")], ids=["unit", "source"])
def test_latency_file_needs_unit_and_source(tmp_path, text, problem):
    bad = tmp_path / "r.toml"
    bad.write_text(text)
    with pytest.raises(PilotDataError, match=problem):
        reflex_latency(bad)


def test_delay_options_checked():
    assert ModelOptions().reflex_delay == 0.0
    for bad in ({"reflex_delay": -0.01}, {"reflex_delay_form": "lagrange"},
                {"reflex_delay_pade": 0}):
        with pytest.raises(ValueError):
            build_pilot_model(muscles=False, **bad)
    with pytest.raises(ValueError, match="operating-point"):
        build_pilot_model(reflex_delay=0.02, reflex_delay_form="pade", reflex_reference="reference")


def test_zero_delay_builds_the_model_unchanged():
    """tau = 0 (whatever the form) adds no state, input or output and the same rates."""
    base, zero = build_pilot_model(), build_pilot_model(reflex_delay=0.0, reflex_delay_form="pade")
    e0, e1 = base.equations(), zero.equations()
    assert e0.state_names == e1.state_names and e0.input_slices == e1.input_slices
    assert list(e0.outputs) == list(e1.outputs)
    assert getattr(e1, "delay_line", None) is None
    rng = np.random.default_rng(0)
    p = e0.param_vector({"a0": rng.uniform(0, 0.3, 16), "kp": 1.7, "kv": 0.3})
    x = e0.state_vector(base.initial_state(0.0)) + 1e-3 * rng.standard_normal(e0.nx)
    u = rng.standard_normal(e0.u.numel())
    r0, r1 = (np.array(e.function()(0.3, x, u, p)).ravel() for e in (e0, e1))
    assert np.array_equal(r0, r1)


def test_exact_form_without_correction_is_the_undelayed_model():
    """d = 0: the delayed model's rates are those of eq. (57) without delay."""
    base, delayed = build_pilot_model(), build_pilot_model(reflex_delay=0.025)
    e0, e1 = base.equations(), delayed.equations()
    assert e1.nx == e0.nx and e1.delay_line.count == 16
    rng = np.random.default_rng(1)
    p = e0.param_vector({"a0": rng.uniform(0.05, 0.3, 16), "kp": 1.7, "kv": 0.3})
    x = e0.state_vector(base.initial_state(0.0)) + 1e-3 * rng.standard_normal(e0.nx)
    u0 = rng.standard_normal(e0.u.numel())
    u1 = np.zeros(e1.u.numel())
    u1[:e0.u.numel()] = u0
    r0, r1 = (np.array(e.function()(0.3, x, u, p)).ravel() for e, u in ((e0, u0), (e1, u1)))
    assert np.allclose(r0, r1, rtol=1e-12, atol=1e-12)


def test_cycle_integrator_refuses_a_delayed_model():
    ci = cycle_integrator(build_pilot_model(reflex_delay=0.025).equations())
    with pytest.raises(ValueError, match="reflex delay"):
        ci.F


# ------------------------------------------------------------ delayed oscillator (toy)
W0, ZETA, K_DELAY, TAU = 2 * np.pi * 2.0, 0.1, 60.0, 0.03


def _delayed_oscillator(cubic=0.0):
    """x'' + 2 z w0 x' + w0^2 x + cubic x^3 + k x(t - tau) = a_y, in the exact-form
    convention: output s = x, input d = s(t - tau) - s(t)."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    u, p = ca.SX.sym("u", 4), ca.SX.sym("p", 1)
    delayed = x[0] + u[3]
    xdot = ca.vertcat(x[1], -W0 ** 2 * x[0] - 2 * ZETA * W0 * x[1] - cubic * x[0] ** 3
                      - K_DELAY * delayed + u[1])
    f = ca.Function("toy", [t, x, u, p], [xdot])
    eq = SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot, nx=2, state_slices={},
                         input_slices={"airframe_accel": slice(0, 3), "toy.d": slice(3, 4)},
                         outputs={"toy.s": x[0]}, function=lambda name="ode": f,
                         delay_line=DelayLine(TAU, ("toy.s",), ("toy.d",)))
    return eq, np.array([0.0])


def _closed_form(freq):
    w = 2 * np.pi * freq
    return 1.0 / (W0 ** 2 - w ** 2 + 2j * ZETA * W0 * w + K_DELAY * np.exp(-1j * w * TAU))


@pytest.mark.parametrize("freq", [1.0, 2.5])
def test_toy_harmonic_balance_and_march_match_the_closed_form(freq):
    eq, p = _delayed_oscillator()
    H = _closed_form(freq)
    prob = PeriodicProblem(eq, np.zeros(2), p, 1.0, axis="vertical", output_index=0)
    sol = prob.solve(freq, tol=1e-12)
    fit = fit_harmonic(sol.tau, sol.theta)
    assert sol.converged
    assert fit.gain == pytest.approx(abs(H), rel=1e-9)
    assert fit.phase_deg == pytest.approx(np.degrees(np.angle(H)), abs=1e-6)
    march = delay_march(eq, np.zeros(2), p, 1.0, freq, 0, DelayMarchOptions(axis="vertical"))
    assert march.converged
    # the Hermite history errs by ~(w h)^4 / 384: with 8 nodes per delay, < 1e-6 here
    assert march.harmonic == pytest.approx(H, rel=1e-6)


def test_steady_states_march_a_delayed_model_by_the_method_of_steps():
    """The sweeps' marching entry point routes a delayed model to the delay march and
    returns the integrator's output grid (closed form as the reference)."""
    from pilotbdft.analysis.steady.marching import SteadyStateProblem, steady_states
    eq, p = _delayed_oscillator()
    problem = SteadyStateProblem(cycle_integrator(eq, axis="vertical"), np.zeros(2), p, 1.0, 0)
    ss = steady_states(problem, [1.3])[1.3]
    assert ss.theta.size == 4 * 64 and ss.converged
    fit = fit_harmonic(ss.tau, ss.theta)
    H = _closed_form(1.3)
    assert fit.gain == pytest.approx(abs(H), rel=1e-6)
    assert fit.phase_deg == pytest.approx(np.degrees(np.angle(H)), abs=1e-4)


def test_toy_nonlinear_harmonic_balance_matches_march():
    eq, p = _delayed_oscillator(cubic=4e4)
    amp, freq = 3.0, 1.7
    prob = PeriodicProblem(eq, np.zeros(2), p, amp, axis="vertical", output_index=0)
    sol = prob.solve(freq, tol=1e-12)
    fit = fit_harmonic(sol.tau, sol.theta, amp)
    march = delay_march(eq, np.zeros(2), p, amp, freq, 0, DelayMarchOptions(axis="vertical"))
    assert sol.converged and march.converged and sol.harmonics > 1
    assert abs(abs(_closed_form(freq)) / fit.gain - 1) > 1e-2   # clearly nonlinear
    assert march.gain == pytest.approx(fit.gain, rel=1e-6)
    assert march.phase_deg == pytest.approx(fit.phase_deg, abs=1e-4)


# --------------------------------------------------------------------------- the pilot
@pytest.fixture(scope="module")
def delayed_pilot():
    pm = build_pilot_model(reflex_delay=reflex_latency())
    p, x = complete_params(pm, SETTING)
    return pm, p, x


def test_pade_linear_pilot_matches_exact_delay_harmonic_balance(delayed_pilot):
    """Small amplitude: the Pade-3 linear pilot against the exact-delay harmonic balance
    within 1 % in gain (and the delay visibly moves the response)."""
    from pilotbdft.analysis.linear.pilot import linear_pilot
    pm, p, x = delayed_pilot
    eq = pm.equations()
    freqs = [1.0, 3.0, 6.0]
    lp = linear_pilot(pm.pade(), pm.pade().equations().param_vector(SETTING))
    gain, phase = lp.bdft(freqs)
    amp = 0.01
    prob = PeriodicProblem(eq, x, p, amp, output_index=eq.state_slices[pm.stick_state].start)
    gain0 = []   # the same linearisation without the delay: (jw I - A)^-1 b
    for k, f in enumerate(freqs):
        sol = prob.solve(f, tol=1e-10)
        fit = fit_harmonic(sol.tau, sol.theta, amp)
        assert gain[k] == pytest.approx(fit.gain, rel=1e-2)
        assert phase[k] == pytest.approx(fit.phase_deg, abs=1.0)
        X1 = prob.split.resolvent_apply(2j * np.pi * f, prob.b * amp / 2j)[prob.out]
        gain0.append(2 * abs(X1) / amp)
    assert np.max(np.abs(gain / np.array(gain0) - 1)) > 0.05   # the delay matters here


@pytest.mark.slow
def test_state_space_export_takes_the_pade_form():
    """`linearize_pilot` runs unchanged on the Pade model: its minimal realisation has the
    undelayed one's states plus n dynamic states per muscle (none of them neutral)."""
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    n = 3
    sizes = []
    for pm in (build_pilot_model(), build_pilot_model(reflex_delay=reflex_latency(),
                                                      reflex_delay_form="pade", reflex_delay_pade=n)):
        sys = linearize_pilot(pm, pm.equations().param_vector(SETTING), reduce_to="minimal",
                              outputs=["stick_angle"])
        sizes.append(sys.nstates)
    assert sizes[1] == sizes[0] + 16 * n


def _growth(pm, kp):
    """Largest real part of the non-neutral eigenvalues at the operating point."""
    eq = pm.equations()
    op = operating_point(pm, eq.param_vector({**SETTING, "kp": kp}))
    idx = _feedback_states(eq)
    A = linearize(eq, op.x, op.p)[0][np.ix_(idx, idx)]
    lam = np.linalg.eigvals(A)
    return float(np.max(lam[np.abs(lam) > 1e-9 * np.linalg.norm(A, 2)].real))


def test_delay_limits_the_reflex_gain():
    """Without delay a larger kp only stiffens the arm (stable at kp = 20); with the
    sourced latency the equilibrium loses stability on the way there (Pade form)."""
    none = build_pilot_model()
    assert _growth(none, 20.0) < 0 and _growth(none, 1.25) < 0
    pade = build_pilot_model(reflex_delay=reflex_latency(), reflex_delay_form="pade")
    assert _growth(pade, 1.25) < 0 < _growth(pade, 20.0)


def test_pade_root_solves_the_exact_characteristic_equation():
    """Past the stability limit (kp = 8) the Pade model's unstable eigenvalue is a root of
    the exact delayed characteristic equation det(lam I - A - B_d C_s (e^(-lam tau) - 1))
    (found from it by fixed-point iteration on the eigenvalues), to 1e-4."""
    tau, kp = reflex_latency(), 8.0
    pm = build_pilot_model(reflex_delay=tau)
    eq, line = pm.equations(), pm.equations().delay_line
    op = operating_point(pm, eq.param_vector({**SETTING, "kp": kp}))
    idx = _feedback_states(eq)
    A, B = linearize(eq, op.x, op.p)
    sig = ca.vertcat(*[eq.outputs[n] for n in line.outputs])
    Cs = np.array(ca.Function("c", [eq.x, eq.p], [ca.jacobian(sig, eq.x)])(op.x, op.p))
    A, BC = A[np.ix_(idx, idx)], B[idx][:, [eq.input_slices[n].start for n in line.inputs]] @ Cs[:, idx]
    pade = build_pilot_model(reflex_delay=tau, reflex_delay_form="pade")
    pe = pade.equations()
    opp = operating_point(pade, pe.param_vector({**SETTING, "kp": kp}))
    ip = _feedback_states(pe)
    lp = np.linalg.eigvals(linearize(pe, opp.x, opp.p)[0][np.ix_(ip, ip)])
    lam = lam0 = lp[np.argmax(lp.real)]
    assert lam0.real > 0
    for _ in range(100):
        ev = np.linalg.eigvals(A + BC * np.expm1(-lam * tau))
        lam, old = ev[np.argmin(np.abs(ev - lam))], lam
        if abs(lam - old) < 1e-12:
            break
    assert abs(lam - lam0) < 1e-4 * abs(lam0)


@pytest.mark.slow
def test_pilot_harmonic_balance_matches_delay_march(delayed_pilot):
    """Three frequencies at 5 m/s^2 (the clip active, harmonics present): harmonic balance
    with the delay against the tight method-of-steps march, 1e-4 in gain."""
    pm, p, x = delayed_pilot
    eq = pm.equations()
    amp, stick = 5.0, eq.state_slices[pm.stick_state].start
    prob = PeriodicProblem(eq, x, p, amp, output_index=stick)
    for f in (1.0, 2.0, 4.0):
        sol = prob.solve(f, tol=1e-11)
        fit = fit_harmonic(sol.tau, sol.theta, amp)
        march = delay_march(eq, x, p, amp, f, stick, DelayMarchOptions(rtol=1e-9, atol=1e-11,
                                                                       tol=1e-7))
        assert sol.converged and march.converged
        assert march.gain == pytest.approx(fit.gain, rel=1e-4)
        assert march.phase_deg == pytest.approx(fit.phase_deg, abs=1e-2)
