"""Pilot-vehicle loop stability: margins against Routh-Hurwitz in closed form, Nyquist
encirclements against closed-loop eigenvalues, the sign convention on a case one can
reason out by hand."""
import control
import numpy as np
import pytest

from pilotbdft.analysis.loop.margins import closed_loop_poles, encirclements, loop_transfer, margins


def _pilot(num, den):
    s = control.ss(control.tf(num, den))
    return control.ss(s.A, s.B, s.C, s.D, inputs=["accel_lateral"], outputs=["stick_angle"])


def _vehicle(num, den):
    s = control.ss(control.tf(num, den))
    return control.ss(s.A, s.B, s.C, s.D, inputs=["stick_angle"], outputs=["specific_force_lateral"])


# second-order pilot P = -b / (s^2 + 2 z1 w1 s + w1^2), vehicle V = c / (s^2 + 2 z2 w2 s + w2^2)
W1, Z1, W2, Z2, B, C = 2 * np.pi * 2.5, 0.3, 2 * np.pi * 1.2, 0.5, 0.02, 300.0


def _analytic_case(scale=1.0):
    P = _pilot([-B * scale], [1, 2 * Z1 * W1, W1 ** 2])
    V = _vehicle([C], [1, 2 * Z2 * W2, W2 ** 2])
    return loop_transfer(P, V)


def _routh_critical():
    """1 + k L = D1 D2 + k b c: quartic s^4 + a3 s^3 + a2 s^2 + a1 s + (a0 + K). Routh-Hurwitz:
    stable iff a3 a2 a1 > a1^2 + a3^2 (a0 + K) (other conditions hold here); the boundary has
    a pole pair at w^2 = a1 / a3."""
    d = np.polymul([1, 2 * Z1 * W1, W1 ** 2], [1, 2 * Z2 * W2, W2 ** 2])
    a3, a2, a1, a0 = d[1:]
    K = (a3 * a2 * a1 - a1 ** 2) / a3 ** 2 - a0
    assert a3 * a2 > a1 and K > 0
    return K / (B * C), np.sqrt(a1 / a3) / (2 * np.pi)


def test_gain_margin_matches_routh_hurwitz():
    L = _analytic_case()
    m = margins(L)
    k_crit, f_crit = _routh_critical()
    assert m.stable
    assert abs(m.gain_margin - k_crit) < 1e-6 * k_crit
    assert abs(m.critical_frequency_hz - f_crit) < 1e-6 * f_crit
    # the closed-loop poles cross the imaginary axis there, at j 2 pi f_crit
    below, above = closed_loop_poles(L, k_crit * (1 - 1e-4)), closed_loop_poles(L, k_crit * (1 + 1e-4))
    assert below.real.max() < 0 < above.real.max()
    assert abs(abs(above[np.argmax(above.real)].imag) - 2 * np.pi * f_crit) < 1e-3


def test_phase_margin_is_the_angle_to_minus_one_at_crossover():
    L = _analytic_case(0.8 * _routh_critical()[0])   # stable, with |L| crossing 1
    m = margins(L)
    f = m.crossover_frequency_hz
    assert m.stable and np.isfinite(f) and 0 < m.phase_margin_deg < 180
    Lc = complex(np.squeeze(L(2j * np.pi * f)))
    assert abs(abs(Lc) - 1) < 1e-9
    assert abs(m.phase_margin_deg - (180 + np.degrees(np.angle(Lc)))) < 1e-6
    # a pure delay of phase_margin / (360 f) seconds puts the loop on the boundary
    tau = m.phase_margin_deg / (360 * f)
    assert abs(Lc * np.exp(-2j * np.pi * f * tau) + 1) < 1e-6


def test_delay_margin_against_a_pade_delay_in_the_loop():
    """The delay margin is the loop delay at which the closed loop goes unstable: with a
    12th-order Pade delay of 0.98 tau in the loop every closed-loop pole is stable, with
    1.02 tau one is not."""
    L = _analytic_case(0.8 * _routh_critical()[0])
    tau = margins(L).delay_margin_s
    assert 0 < tau < np.inf
    for factor, stable in ((0.98, True), (1.02, False)):
        D = control.ss(control.tf(*control.pade(factor * tau, 12)))
        Ld = control.series(D, control.ss(L.A, L.B, L.C, L.D))
        assert (closed_loop_poles(Ld).real.max() < 0) == stable, factor


@pytest.mark.parametrize("k", [0.3, 0.9, 1.1, 3.0])
def test_nyquist_encirclements_agree_with_eigenvalues(k):
    L = _analytic_case()
    k_crit, _ = _routh_critical()
    unstable = int(np.sum(closed_loop_poles(L, k * k_crit).real > 0))
    assert encirclements(L, k * k_crit) + margins(L).open_loop_rhp_poles == unstable
    assert (unstable > 0) == (k > 1)


@pytest.mark.parametrize("k", [0.5, 2.0, 6.0])
def test_nyquist_with_an_open_loop_unstable_vehicle(k):
    """Vehicle with a real unstable pole (+0.5 1/s): Z = N + P holds, and the loop is
    stabilised only for a band of gearings."""
    P = _pilot([-1.0, -4.0], [1, 2 * 0.4 * 8, 64])
    V = _vehicle([30.0], [1, -0.5])
    L = loop_transfer(P, V)
    m = margins(L)
    assert m.open_loop_rhp_poles == 1
    z = int(np.sum(closed_loop_poles(L, k).real > 0))
    assert encirclements(L, k) + 1 == z


def test_sign_convention_positive_feedback_by_hand():
    """P = +1/(s+1) (stick follows the specific force), V = g0 (force per stick angle):
    theta' = -theta + k g0 theta is unstable for k g0 > 1, so the gain margin is 1/g0 and
    the boundary is a real pole at s = 0. With the opposite sign the loop never goes unstable."""
    g0 = 0.5
    P = _pilot([1.0], [1.0, 1.0])
    Vs = control.ss([[-1e3]], [[1e3]], [[g0]], [[0.0]], inputs=["stick_angle"],
                    outputs=["specific_force_lateral"])   # g0 with a fast 1e3 1/s lag
    m = margins(loop_transfer(P, Vs))
    assert m.stable and abs(m.gain_margin - 1 / g0) < 1e-6 and m.critical_frequency_hz == 0.0
    Vn = control.ss([[-1e3]], [[1e3]], [[-g0]], [[0.0]], inputs=["stick_angle"],
                    outputs=["specific_force_lateral"])
    assert margins(loop_transfer(P, Vn)).gain_margin == np.inf


def test_default_pilot_with_example_vehicle_boundary_is_real():
    """On the linearised default pilot: at the critical gearing a closed-loop pole pair
    crosses the imaginary axis at the critical frequency."""
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.vehicle import load_vehicle
    pm = build_pilot_model()
    eq = pm.equations()
    pv = eq.param_vector({"kp": 0.5, "alpha": 1.0, "a0": np.full(len(pm.muscles), 0.02)})
    P = linearize_pilot(pm, pv, reduce_to="minimal", inputs=["accel_lateral", "accel_vertical"],
                        outputs=["stick_angle"])
    L = loop_transfer(P, load_vehicle().sys)
    m = margins(L)
    assert np.isfinite(m.gain_margin)
    k = m.gain_margin
    lo, hi = closed_loop_poles(L, k * (1 - 1e-5)), closed_loop_poles(L, k * (1 + 1e-5))
    assert (lo.real.max() < 0) == m.stable and (hi.real.max() > 0) == m.stable
    crossing = hi[np.argmax(hi.real)] if m.stable else lo[np.argmax(lo.real)]
    assert abs(abs(crossing.imag) / (2 * np.pi) - m.critical_frequency_hz) < 1e-3 * m.critical_frequency_hz
    assert encirclements(L, 1.0) + m.open_loop_rhp_poles == int(np.sum(closed_loop_poles(L).real > 0))


def test_harmonic_balance_on_a_saturating_describing_function():
    """N(A) = N_lin / (1 + A/A0) (a softening pilot): the balance gearing is
    k_A = k_lin (1 + A/A0), so at gearing k the limit cycle has A = A0 (k / k_lin - 1),
    at the linear critical frequency, and it is stable (k_A grows with A)."""
    import xarray as xr
    from pilotbdft.analysis.loop.describing import harmonic_balance, limit_cycles
    L = _analytic_case()
    k_lin, f_crit = _routh_critical()
    f = np.linspace(0.6 * f_crit, 1.4 * f_crit, 400)
    Pf = np.array([complex(np.squeeze(_pilot([-B], [1, 2 * Z1 * W1, W1 ** 2])(2j * np.pi * x))) for x in f])
    V = lambda x: C / ((2j * np.pi * np.asarray(x)) ** 2 + 2 * Z2 * W2 * 2j * np.pi * np.asarray(x) + W2 ** 2)
    A, A0 = np.geomspace(0.1, 10, 9), 2.0
    N = Pf[None, :] / (1 + A[:, None] / A0)
    df = xr.Dataset({"N_real": (("amplitude", "frequency"), N.real), "N_imag": (("amplitude", "frequency"), N.imag),
                     "stick_amplitude": (("amplitude", "frequency"), np.abs(N) * A[:, None])},
                    coords={"amplitude": A, "frequency": f})
    bal = harmonic_balance(df, V, fine=20000)
    for a, (fc, k) in zip(A, bal):
        assert abs(k - k_lin * (1 + a / A0)) < 1e-4 * k and abs(fc - f_crit) < 1e-4 * f_crit
    (lc,) = limit_cycles(df, bal, 2.5 * k_lin)
    assert lc["stable"] and abs(lc["amplitude_mps2"] - A0 * 1.5) < 0.02 * A0 * 1.5
    del L
