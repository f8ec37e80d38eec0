"""External inputs: an `Input` element feeding a modulated source through a signal link,
given at simulation time as a CasADi-compatible callable of t or as sampled (t, values),
against analytic forced responses."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pilotbdft.bondgraph import (C, I, Function, Input, MSe, One, R, Model, generate,
                                 simulate)

MASS, DAMP = 0.5, 1.5


def mass_damper(size=1, gain=None):
    """m v' = u - b v, the force u coming from an Input (optionally through a gain block)."""
    m = Model("mass_damper")
    inp = m.add(Input("force", size=size, unit="N"))
    mse = m.add(MSe("F", lambda s: s["value"], size=size, signal_inputs=("value",)))
    if gain is None:
        m.connect_signal(inp, "u", mse, "value")
    else:
        g = m.add(Function("gain", lambda s: gain * s["in"], signal_inputs=("in",)))
        m.connect_signal(inp, "u", g, "in")
        m.connect_signal(g, "y", mse, "value")
    j = m.add(One("v", size))
    m.bond(mse, j)
    m.bond(j, m.add(I("m", MASS, size=size)))
    m.bond(j, m.add(R("b", DAMP, size=size)))
    return m


def forced_velocity(t, w, amp=1.0):
    """v(0) = 0, m v' + b v = amp sin(w t)."""
    den = DAMP ** 2 + (MASS * w) ** 2
    return amp * (DAMP * np.sin(w * t) - MASS * w * np.cos(w * t)
                  + MASS * w * np.exp(-DAMP * t / MASS)) / den


@pytest.mark.parametrize("method", ["cvodes", "scipy"])
def test_callable_input_sine_force(method):
    eq = generate(mass_damper())
    assert eq.input_names == ["force"]
    t = np.linspace(0.0, 6.0, 301)
    ds = simulate(eq, t_grid=t, inputs={"force": lambda tt: ca.sin(2 * tt)}, method=method,
                  rtol=1e-10, atol=1e-12, outputs=["m.p", "b1.e"])
    tol = 1e-8 if method == "cvodes" else 1e-5
    np.testing.assert_allclose(ds["m.p"].values / MASS, forced_velocity(t, 2.0), atol=tol)
    np.testing.assert_allclose(ds["b1.e"].values, np.sin(2 * t), atol=1e-12)


def test_input_through_signal_block():
    eq = generate(mass_damper(gain=3.0))
    t = np.linspace(0.0, 4.0, 201)
    ds = simulate(eq, t_grid=t, inputs={"force": lambda tt: ca.sin(2 * tt)}, rtol=1e-10,
                  atol=1e-12, outputs=["m.p"])
    np.testing.assert_allclose(ds["m.p"].values / MASS, forced_velocity(t, 2.0, 3.0), atol=1e-8)


def test_vector_input_on_a_multibond():
    eq = generate(mass_damper(size=2))
    t = np.linspace(0.0, 4.0, 201)
    ds = simulate(eq, t_grid=t, inputs={"force": lambda tt: ca.vertcat(ca.sin(2 * tt),
                                                                         2 * ca.sin(0.5 * tt))},
                  rtol=1e-10, atol=1e-12, outputs=["m.p"])
    v = ds["m.p"].values / MASS
    np.testing.assert_allclose(v[:, 0], forced_velocity(t, 2.0), atol=1e-8)
    np.testing.assert_allclose(v[:, 1], forced_velocity(t, 0.5, 2.0), atol=1e-8)


def rc_circuit(Rv, Cap):
    """Voltage input across R in series with C: R q' + q / Cap = u."""
    m = Model("rc")
    inp = m.add(Input("u", unit="V"))
    src = m.add(MSe("V", lambda s: s["u"], signal_inputs=("u",)))
    m.connect_signal(inp, "u", src, "u")
    j = m.add(One("i"))
    m.bond(src, j)
    m.bond(j, m.add(R("R", Rv)))
    m.bond(j, m.add(C("C", 1.0 / Cap)))
    return m


@pytest.mark.parametrize("method", ["cvodes", "scipy"])
def test_sampled_ramp_input_rc(method):
    """Two samples of a ramp are interpolated exactly; q = C a (t - tau (1 - e^-t/tau))."""
    Rv, Cap, a = 2.0, 0.25, 1.5
    tau = Rv * Cap
    eq = generate(rc_circuit(Rv, Cap))
    t = np.linspace(0.0, 3.0, 151)
    ds = simulate(eq, t_grid=t, inputs={"u": (np.array([0.0, 3.0]), np.array([0.0, 3.0 * a]))},
                  method=method, rtol=1e-10, atol=1e-12, outputs=["C.q", "b1.e"])
    q = Cap * a * (t - tau * (1 - np.exp(-t / tau)))
    tol = 1e-9 if method == "cvodes" else 1e-6
    np.testing.assert_allclose(ds["C.q"].values, q, atol=tol)
    np.testing.assert_allclose(ds["b1.e"].values, a * t, atol=1e-12)


def test_sampled_sine_input_rc():
    """Finely sampled sin(2t): the linear interpolation error (h^2/8 max|u''| = 2e-6) bounds
    the difference to the analytic response."""
    Rv, Cap, w = 2.0, 0.25, 2.0
    tau = Rv * Cap
    eq = generate(rc_circuit(Rv, Cap))
    ts = np.linspace(0.0, 5.0, 2501)
    t = np.linspace(0.0, 5.0, 101)
    ds = simulate(eq, t_grid=t, inputs={"u": (ts, np.sin(w * ts))}, rtol=1e-10, atol=1e-12,
                  outputs=["C.q"])
    # tau q' + q = Cap sin(w t), q(0) = 0
    den = 1 + (w * tau) ** 2
    q = Cap * (np.sin(w * t) - w * tau * np.cos(w * t) + w * tau * np.exp(-t / tau)) / den
    np.testing.assert_allclose(ds["C.q"].values, q, atol=2e-6 * Cap)


def test_missing_input_defaults_to_zero_and_constant_input():
    eq = generate(rc_circuit(2.0, 0.25))
    t = np.linspace(0.0, 2.0, 21)
    ds = simulate(eq, t_grid=t, outputs=["C.q"])
    assert np.all(ds["C.q"].values == 0.0)
    ds = simulate(eq, t_grid=t, inputs={"u": 4.0}, rtol=1e-10, atol=1e-12, outputs=["C.q"])
    np.testing.assert_allclose(ds["C.q"].values, 0.25 * 4.0 * (1 - np.exp(-t / 0.5)), atol=1e-9)
