"""The linear pilot (analysis.linear.pilot): one operating point, a stated rule for muscles on
the reflex kink, stability checked, and each answer checked against the nonlinear pilot.

References: central differences of the generated nonlinear rates (brute force), harmonic
balance of the nonlinear pilot at a small amplitude, and a free response of the nonlinear
model started next to an equilibrium that the rule calls unstable."""
import json

import numpy as np
import pytest

from pilotbdft.analysis.linear.modal import _feedback_states
from pilotbdft.analysis.linear.clips import KINK_TOL, ClipLinearisation, clip_slopes
from pilotbdft.analysis.linear.pilot import UnstableEquilibrium, linear_check, linear_pilot
from pilotbdft.analysis.linear.statespace import freqresp, linearize_pilot
from pilotbdft.pilot.assembly import build_pilot_model

# the case: kp = 1.25, alpha = 1 and the optimised a0 with 13 muscles exactly at 0
A0_KINKED = np.array([0, 0.047976, 0, 0, 0, 0, 0, 0.052075, 0, 0, 0, 0, 0, 0, 0, 0.033153])
FREQS = [0.8, 2.0, 4.0]


@pytest.fixture(scope="module")
def pm():
    return build_pilot_model()


def _stick_gain(pm, a0, kp=1.25, alpha=1.0):
    p = pm.equations().param_vector({"kp": kp, "alpha": alpha, "a0": a0})
    sys = linearize_pilot(pm, p, reduce_to="minimal", inputs=["accel_lateral"],
                          outputs=["stick_angle"])
    return np.abs(freqresp(sys, FREQS)[0, 0]), sys.linear_pilot


def test_clip_slopes_by_tolerance_not_by_sign():
    s = clip_slopes([0.0, 1e-12, -1e-12, KINK_TOL * 0.99, 2 * KINK_TOL, 0.5, -0.1, 1.0, 1 + 1e-13, 1.2])
    np.testing.assert_array_equal(s, [0.5, 0.5, 0.5, 0.5, 1.0, 1.0, 0.0, 0.5, 0.5, 0.0])


def test_round_off_at_the_kink_does_not_move_the_linear_gain(pm):
    """The issue's criterion: every zero of a0 replaced by +1e-12 (or -1e-12) leaves the stick
    gain at 0.8, 2 and 4 Hz unchanged to 1e-6. Without the rule, +1e-12 gave every kinked
    muscle the full slope and the 0.8 Hz gain moved from 0.0132 to 0.0114."""
    g0, lp = _stick_gain(pm, A0_KINKED)
    assert len(lp.on_kink) == 13 and lp.growth_rate < 0
    for tiny in (1e-12, -1e-12):
        g, _ = _stick_gain(pm, np.where(A0_KINKED == 0, tiny, A0_KINKED))
        np.testing.assert_allclose(g, g0, rtol=1e-6)


def test_rule_points_weighted_at_half_are_the_central_difference_of_the_rates(pm):
    """The rule's Jacobian is a weighted sum over its points, affine in each clip slope. At a
    kink the central difference (f(x + h d) - f(x - h d)) / 2h of a piecewise linear law takes
    the mean of its two slopes, so the points weighted for slope 1/2 on every kinked muscle
    must give the central difference of the generated (clipped) rates along any direction d,
    to O(h^2) of the smooth part."""
    import casadi as ca
    import dataclasses
    eq = pm.equations()
    lp = linear_pilot(pm, eq.param_vector({"kp": 1.25, "alpha": 1.0, "a0": A0_KINKED}))
    k = len(lp.on_kink)
    half = dataclasses.replace(lp, weights=np.array([1 - k / 2] + [0.5] * k))
    f = ca.Function("f", [eq.x, eq.p], [ca.substitute(eq.xdot, eq.u, ca.DM.zeros(eq.u.shape))])
    A, _ = half.jacobians()
    idx = _feedback_states(eq)
    rng = np.random.default_rng(3)
    for _ in range(3):
        d = np.zeros(eq.nx)
        d[idx] = rng.standard_normal(idx.size) * np.abs(lp.x[idx]).clip(1e-3)
        h = 1e-6
        central = (np.array(f(lp.x + h * d, lp.p)) - np.array(f(lp.x - h * d, lp.p))).ravel() / (2 * h)
        one_sided = (np.array(f(lp.x + h * d, lp.p)) - np.array(f(lp.x, lp.p))).ravel() / h
        exact = A @ d
        scale = np.linalg.norm(exact)
        assert np.linalg.norm(exact - central) < 1e-5 * scale
        assert np.linalg.norm(exact - one_sided) > 1e-3 * scale   # the kink is really there


def test_clip_describing_function_is_the_fourier_coefficient_by_quadrature():
    """clip_mean and clip_fundamental against the mean and first cosine coefficient of
    max(0, m + a cos t) sampled on 4096 points (the trapezoidal rule on a periodic function
    with one kink per side: error O(1/N^2))."""
    from pilotbdft.analysis.linear.kink import clip_fundamental, clip_mean, saturation
    t = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    for m in (-1.5, -0.7, -0.2, 0.0, 0.3, 0.9, 1.4):
        w = np.maximum(0.0, m + np.cos(t))
        assert abs(clip_mean(m, 1.0) - w.mean()) < 1e-6
        assert abs(clip_fundamental(m, 1.0) - 2 * np.mean(w * np.cos(t))) < 1e-6
    for b, a in ((0.5, 0.3), (0.2, 0.4), (0.9, 0.7), (0.5, 2.0), (1.0, 0.1), (-0.1, 0.05)):
        w = np.clip(b + a * np.cos(t), 0.0, 1.0)   # the two-sided clip of eq. (57)
        mean, gain = saturation(b, a)
        assert abs(mean - w.mean()) < 1e-6 and abs(gain - 2 * np.mean(w * np.cos(t)) / a) < 1e-5


def test_describing_slopes_against_a_brute_force_simulation():
    """A toy loop with one one-sided clip w = max(0, x1) whose half-wave mean, through a slow
    filter x2 (T = 20 s), shifts the clip's bias (k = -2), and whose output x3 is the clip's
    fundamental through a fast filter. The solved slope, put into the linear model, must give
    the fundamental of x3 that a tight simulation of the piecewise-linear system finds. What
    the describing function leaves out is the clip's harmonics through x2, attenuated by
    1/(2 w T) ~ 2e-3 relative and fed back with |k| = 2: well inside the 1 % asserted."""
    from scipy.integrate import solve_ivp
    from pilotbdft.analysis.linear.kink import ClipLoop, describing_slopes
    from pilotbdft.analysis.linear.modal import modal_split
    T, k, f = 20.0, -2.0, 2.0
    A = np.array([[-1.0, k, 0.0], [0.0, -1 / T, 0.0], [0.0, 0.0, -1.0]])
    g, c, b = np.array([0.0, 1 / T, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    loop = ClipLoop(modal_split(A), b, g[:, None], c[None, :], np.zeros(1))
    (slope,), residual = describing_slopes(loop, 1.0, f)
    assert residual < 1e-9 and 0.1 < slope < 0.5     # the mean shift lowers it below 1/2
    w = 2 * np.pi * f
    Y = np.linalg.solve(1j * w * np.eye(3) - (A + slope * np.outer(g, c)), b)[2]
    rhs = lambda t, x: A @ x + b * np.sin(w * t) + g * max(0.0, x[0])
    t_end = 10 * T
    tt = np.linspace(t_end - 10 / f, t_end, 4001)[:-1]
    x3 = solve_ivp(rhs, (0, t_end), np.zeros(3), t_eval=tt, rtol=1e-10, atol=1e-12,
                   max_step=0.01).y[2]
    fundamental = 2 * np.mean(x3 * np.exp(-1j * w * tt)) * 1j   # phasor against sin(w t)
    assert abs(abs(Y) / abs(fundamental) - 1) < 0.01


def test_kinked_linear_pilot_agrees_with_harmonic_balance(pm):
    """The issue's case (13 muscles on the kink): the linear pilot, and the state-space model
    that `linearize` writes from it, within the stated 1 % of harmonic balance at 0.1 m/s^2
    at 0.8, 2 and 4 Hz. (The zero-mean half slope missed by 1.3 % at 0.8 Hz.)"""
    g_ss, lp = _stick_gain(pm, A0_KINKED)
    check = linear_check(lp)
    assert len(lp.on_kink) == 13 and check["verdict"] == "agrees", check
    np.testing.assert_allclose(g_ss, check["gain_nonlinear"], rtol=0.01)


def test_linear_pilot_agrees_with_harmonic_balance_off_the_kink(pm):
    """With every activation inside (0, 1) the rule is plain linearisation: at 0.1 m/s^2
    harmonic balance of the nonlinear pilot must agree to well within the 1 % rule."""
    lp = linear_pilot(pm, pm.equations().param_vector({"kp": 0.5, "alpha": 1.0,
                                                       "a0": np.full(16, 0.05)}))
    check = linear_check(lp)
    assert lp.on_kink == [] and check["verdict"] == "agrees"
    assert check["max_gain_relative_difference"] < 1e-4
    assert np.max(np.abs(check["phase_difference_deg"])) < 0.01


def test_an_unstable_equilibrium_is_refused_and_is_unstable(pm):
    """A negative reflex gain (the reflex pushing with the stretch) destabilises the held
    posture: linear_pilot refuses it naming a positive eigenvalue, and a free response of
    the nonlinear model started 1e-6 rad from that equilibrium runs away from it: its
    distance grows by more than 5x from the first second to the second (e^lambda = 36)."""
    from pilotbdft.analysis.equilibrium import settle
    from pilotbdft.analysis.operating import operating_point
    eq = pm.equations()
    p = eq.param_vector({"kp": -5.0, "alpha": 1.0, "a0": np.full(16, 0.3)})
    with pytest.raises(UnstableEquilibrium) as err:
        linear_pilot(pm, p)
    assert err.value.eigenvalue.real > 0 and "eigenvalue +" in str(err.value)
    op = operating_point(pm, p)
    ist = eq.state_slices[pm.stick_state].start
    x0 = op.x.copy()
    x0[ist] += 1e-6
    x1, _ = settle(eq, op.p, x0, t_settle=1.0, max_rounds=1)
    x2, _ = settle(eq, op.p, x1, t_settle=1.0, max_rounds=1)
    assert abs(x2[ist] - op.x[ist]) > 5 * abs(x1[ist] - op.x[ist]) > 0


def test_reflex_arguments_are_a0_at_the_operating_point(pm):
    """Under the operating-point reading the stretch is zero at the equilibrium, so the
    clip's argument is a0 itself."""
    lp = linear_pilot(pm, pm.equations().param_vector({"kp": 1.25, "a0": A0_KINKED}))
    np.testing.assert_allclose(ClipLinearisation(pm, lp.x, lp.p).arguments, A0_KINKED, atol=1e-12)


def test_linearize_json_is_strict_and_carries_the_check(tmp_path):
    from pilotbdft.jobs.linearize import run_linearize

    def strict(text):
        def refuse(c):
            raise ValueError(f"non-strict JSON constant {c}")
        return json.loads(text, parse_constant=refuse)
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.linearize import StateSpaceOptions
    run_linearize(setting=Setting(0.5, alpha=1.0), activations=Activations("0.05"),
                  options=StateSpaceOptions("minimal"), out=tmp_path)
    doc = strict((tmp_path / "linearize.json").read_text())
    assert doc["check"]["verdict"] == "agrees"
    assert doc["linear_pilot"]["muscles_on_kink"] == []
    assert set(doc["a0"]) == set(build_pilot_model().muscle_labels)


def test_reflex_split_by_muscle_is_the_jacobian_with_the_reflex_off(pm):
    """A = A0 + sum_i s_i g_i c_i^T: removing every muscle's rank-one reflex term from the
    rule's Jacobian must give the Jacobian generated with kp = kv = 0 and every activation
    kept (an independent evaluation of the model), on and off the kink; with every term the
    gain is the linear pilot's."""
    from pilotbdft.analysis.linear.reflex import reflex_by_muscle
    for a0 in (np.full(16, 0.05), A0_KINKED):
        lp = linear_pilot(pm, pm.equations().param_vector({"kp": 1.25, "alpha": 1.0, "a0": a0}))
        table = reflex_by_muscle(lp, FREQS)
        assert table["split_residual"] < 1e-9
        assert len(table["muscles"]) == 16
        g_lin, _ = lp.bdft(FREQS)
        np.testing.assert_allclose(table["gain_with_reflex"], g_lin, rtol=1e-9)


def test_a_delayed_reflex_is_linearised_in_its_pade_form():
    """A delay has no finite state space: linear_pilot on the exact-delay model is the
    linear pilot of its Pade form (never the undelayed linearisation), and the delay
    changes the gain."""
    from pilotbdft.pilot.assembly import ModelOptions
    exact = build_pilot_model(None, ModelOptions(reflex_delay=0.025))
    p = exact.equations().param_vector({"kp": 1.25, "a0": np.full(16, 0.05)})
    lp = linear_pilot(exact, p)
    assert lp.pm.options.reflex_delay_form == "pade"
    g, _ = lp.bdft(FREQS)
    g_pade, _ = linear_pilot(exact.pade(), p).bdft(FREQS)
    g_none, _ = linear_pilot(build_pilot_model(), p).bdft(FREQS)
    np.testing.assert_allclose(g, g_pade, rtol=1e-12)
    assert np.max(np.abs(g / g_none - 1)) > 1e-3


@pytest.mark.slow
def test_linearize_amplitude_writes_the_describing_function_pilot(tmp_path, capsys):
    """At a vanishing amplitude and an interior a0 (no clip at a bound) the describing
    function is the linear pilot: every frequency agrees within the 1 % rule, and the
    file holds the same numbers as linearize.json."""
    import json
    from pilotbdft.cli import main
    assert main(["linearize", "--a0", "0.05", "--amplitude", "0.01", "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "linearize.json").read_text())["describing_function"]
    assert rec["verdict"] == "agrees" and len(rec["frequencies_hz"]) == 13
    npz = np.load(tmp_path / "pilot_describing.npz")
    assert np.allclose(np.abs(npz["response"]), rec["gain_nonlinear"], rtol=1e-12)
    assert "describing-function pilot at 0.01 m/s^2" in capsys.readouterr().out
