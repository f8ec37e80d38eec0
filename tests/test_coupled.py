"""The nonlinear pilot coupled to the example vehicle in one generated system confirms the
linear margin: below the critical gearing a disturbance decays, above it grows, and the
measured rate matches the predicted closed-loop pole within 5 %."""
import numpy as np
import pytest

from pilotbdft.analysis.loop.coupled import check_margin, growth_rate
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.vehicle import load_vehicle


def test_growth_rate_fit_recovers_a_known_damped_sinusoid():
    t = np.linspace(0, 6, 1200)
    y = 0.3 + np.exp(-0.4 * t) * (np.cos(9.0 * t) + 0.2 * np.sin(9.0 * t))
    s, w = growth_rate(t, y, -0.3, 8.5)
    assert abs(s + 0.4) < 1e-8 and abs(w - 9.0) < 1e-8


@pytest.mark.slow
def test_coupled_nonlinear_simulation_confirms_the_linear_margin():
    pm = build_pilot_model()
    pv = pm.equations().param_vector({"kp": 0.5, "alpha": 1.0, "a0": np.full(len(pm.muscles), 0.02)})
    m, rows = check_margin(build_pilot_model, pv, load_vehicle().sys, factors=(0.9, 1.1))
    below, above = rows
    assert below["sigma_measured"] < 0 < above["sigma_measured"]
    for r in rows:
        assert abs(r["sigma_measured"] - r["sigma_predicted"]) < 0.05 * abs(r["sigma_predicted"])
        assert abs(r["frequency_measured_hz"] - m.critical_frequency_hz) < 0.05 * m.critical_frequency_hz


@pytest.mark.slow
def test_small_amplitude_describing_function_gives_the_linear_margin():
    """Harmonic balance on nonlinear sweeps at 0.05 m/s^2 reproduces the linear gain
    margin and critical frequency (the describing function tends to the linear BDFT)."""
    from pilotbdft.analysis.loop.describing import describing_function, harmonic_balance
    from pilotbdft.analysis.loop.margins import loop_transfer, margins
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    pm = build_pilot_model()
    a0 = np.full(len(pm.muscles), 0.02)
    pv = pm.equations().param_vector({"kp": 0.5, "alpha": 1.0, "a0": a0})
    veh = load_vehicle()
    P = linearize_pilot(pm, pv, reduce_to="minimal", inputs=["accel_lateral", "accel_vertical"],
                        outputs=["stick_angle"])
    m = margins(loop_transfer(P, veh.sys))
    df = describing_function(SweepRunner(pm), Setting(0.5, 0.0, 1.0), a0,
                             np.linspace(1.3, 1.7, 5), [0.05])
    (fc, k), = harmonic_balance(df, lambda f: veh.freqresp(f)[0])
    assert abs(k - m.gain_margin) < 2e-3 * m.gain_margin
    assert abs(fc - m.critical_frequency_hz) < 2e-3 * m.critical_frequency_hz


# kp = 0.5, alpha = 1: the activations eq. (59) gives (13 muscles exactly at a0 = 0, on the kink)
A0_OPTIMISED_KP05 = np.array([0, 0.0531006, 0, 0, 0, 0, 0, 0.0538932, 0, 0, 0, 0, 0, 0, 0, 0.0377386])


def _kinked_margin():
    from pilotbdft.analysis.loop.margins import loop_transfer, margins
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    pm = build_pilot_model()
    pv = pm.equations().param_vector({"kp": 0.5, "alpha": 1.0, "a0": A0_OPTIMISED_KP05})
    P = linearize_pilot(pm, pv, reduce_to="minimal", inputs=["accel_lateral", "accel_vertical"],
                        outputs=["stick_angle"])
    assert len(P.linear_pilot.on_kink) == 13
    return pm, pv, margins(loop_transfer(P, load_vehicle().sys))


def test_kink_rule_margin_is_the_describing_functions_small_amplitude_boundary():
    """With 13 muscles on the kink, the linear pilot's gain margin agrees within 1 % with the
    boundary harmonic balance finds on nonlinear sweeps at 0.05 m/s^2 (independent of any
    linearisation). Reading every kinked muscle at slope 0 or 1 instead misses it by far more
    (0.0114 against 0.0158 rad/(m/s^2) at 0.8 Hz for kp = 1.25)."""
    from pilotbdft.analysis.loop.describing import describing_function, harmonic_balance
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    pm, pv, m = _kinked_margin()
    veh = load_vehicle()
    fc0 = m.critical_frequency_hz
    df = describing_function(SweepRunner(pm), Setting(0.5, 0.0, 1.0), A0_OPTIMISED_KP05,
                             np.linspace(0.9, 1.1, 5) * fc0, [0.05])
    (fc, k), = harmonic_balance(df, lambda f: veh.freqresp(f)[0])
    assert abs(k - m.gain_margin) < 0.01 * m.gain_margin
    assert abs(fc - fc0) < 0.01 * fc0


@pytest.mark.slow
def test_coupled_simulation_brackets_the_kink_rule_margin_within_one_percent():
    """The nonlinear pilot coupled to the vehicle in one time simulation: a disturbance
    decays at 0.99 x the linear pilot's gain margin and grows at 1.01 x, so the simulated
    stability boundary lies within 1 % of the margin (the bisection's bracket)."""
    pm, pv, m = _kinked_margin()
    _, rows = check_margin(build_pilot_model, pv, load_vehicle().sys, factors=(0.99, 1.01),
                           duration=12.0)
    below, above = rows
    assert below["sigma_measured"] < 0 < above["sigma_measured"], rows
