"""The nonlinear pilot coupled to the example vehicle in one generated system confirms the
linear margin: below the critical gearing a disturbance decays, above it grows, and the
measured rate matches the predicted closed-loop pole within 5 %."""
import numpy as np
import pytest

from pilotbdft.analysis.coupled import check_margin, growth_rate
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
