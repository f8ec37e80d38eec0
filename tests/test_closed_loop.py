"""Limit cycles by harmonic balance of the closed loop (`analysis.loop.closed`), checked
against the coupled time simulation of the nonlinear pilot and the vehicle."""
from types import SimpleNamespace

import numpy as np
import pytest

from pilotbdft.analysis.linear.pilot import linear_pilot
from pilotbdft.analysis.loop import closed
from pilotbdft.analysis.steady.marching import SteadyStateProblem
from pilotbdft.analysis.steady.periodic import PeriodicProblem
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.vehicle import load_vehicle


def test_harmonic_loop_feeds_back_every_harmonic_but_the_first():
    """Brute force: the feedback input against the sum k Re(V(h w) Theta_h e^{jhwt})."""
    rng = np.random.default_rng(3)
    n, w, k = 32, 2 * np.pi * 1.5, 1.7
    t = np.arange(n) / n / 1.5
    theta = 0.02 + rng.normal(size=n) * 0.01
    V = lambda f: 1.0 / (1.0 + 0.3j * np.asarray(f, float))
    loop = closed.HarmonicLoop(V, k, 0, 0.005, np.array([0.0, 1.0]))
    got = loop(t, theta[None, :], w)
    want = np.zeros(n)
    for h in [0] + list(range(2, n // 2)):
        c = np.sum((theta - 0.005) * np.exp(-1j * h * w * t)) / n
        want += (1 if h == 0 else 2) * np.real(k * V(h * w / (2 * np.pi)) * c * np.exp(1j * h * w * t))
    assert np.allclose(got[0], 0.0) and np.allclose(got[1], want, atol=1e-12)


def test_open_loop_is_the_plain_harmonic_balance():
    """With a vehicle that feeds back nothing, the closed-loop response is the pilot's own."""
    pm = build_pilot_model(with_pilot=False)
    at = SteadyStateProblem.at_rest(pm, 0.1)
    eq = pm.equations()
    open_loop = closed.ClosedLoop(pm, SimpleNamespace(x=at.x0, p=at.pvec),
                                  lambda f: 0 * np.asarray(f, complex))
    N, _ = open_loop.response(1.0, 0.1, 2.0)
    sol = PeriodicProblem(eq, at.x0, at.pvec, 0.1, output_index=at.stick_index).solve(2.0)
    c = 2.0 * np.mean(np.asarray(sol.theta) * np.exp(-2j * np.pi * np.asarray(sol.tau)))
    assert N == pytest.approx(c / (-1j * 0.1), rel=1e-9)


def test_vehicle_state_is_the_steady_response_of_each_harmonic():
    """The vehicle's state on the orbit, against the time march of its own equations."""
    from scipy.integrate import solve_ivp
    veh = load_vehicle().sys
    A, B = np.asarray(veh.A), np.asarray(veh.B).ravel()
    f, k, n = 1.4, 1.5, 64
    tau = np.arange(n) / n
    theta = 0.1 * np.sin(2 * np.pi * tau) + 0.01 * np.cos(4 * np.pi * tau) + 0.02
    x0 = closed._vehicle_state(veh, k, theta, 2 * np.pi * f)
    th = lambda t: 0.1 * np.sin(2 * np.pi * f * t) + 0.01 * np.cos(4 * np.pi * f * t) + 0.02
    run = solve_ivp(lambda t, x: A @ x + B * k * th(t), (0, 1 / f), x0, rtol=1e-11, atol=1e-12)
    assert np.allclose(run.y[:, -1], x0, atol=1e-7 * max(1.0, np.max(np.abs(x0))))


@pytest.fixture(scope="module")
def cycle():
    """kp 0.5, a0 0.02, gearing 1.79 x nominal (3.4 % above the linear margin 1.732): the
    cycle by closed-loop harmonic balance, started from the first-harmonic describing
    function's estimate; with the vehicle, linear pilot, stick index and closed loop."""
    pm = build_pilot_model()
    eq = pm.equations()
    veh = load_vehicle()
    lp = linear_pilot(pm, eq.param_vector({"kp": 0.5, "alpha": 1.0, "a0": np.full(16, 0.02)}))
    loop = closed.ClosedLoop(pm, lp, lambda f: veh.freqresp(f)[0])
    lc = loop.limit_cycle(1.79, 5.3, 1.48)
    return SimpleNamespace(veh=veh, lp=lp, i=loop.stick_index, loop=loop, lc=lc)


@pytest.mark.slow
def test_closed_loop_limit_cycle_is_where_the_coupled_simulation_goes(cycle):
    """The cycle (`cycle`) is an orbit of the coupled time simulation (20 periods on it
    move its amplitude by < 1 %), and the simulation from rest reaches its amplitude within
    5 %."""
    c, lc = cycle, cycle.lc
    assert lc.converged
    _, sol = c.loop.response(lc.gain, lc.amplitude_mps2, lc.frequency_hz)
    on = closed.check_on_coupled(build_pilot_model, c.veh.sys, lc, sol, c.lp, c.i, periods=20)
    assert abs(on["relative_change"]) < 0.01 and on["relative_spread"] < 0.01
    rest = closed.from_rest(build_pilot_model, c.veh.sys, 1.79, c.lp, c.i, lc.frequency_hz, 120.0)
    assert abs(rest["amplitude_mean_mps2"] / lc.amplitude_mps2 - 1) < 0.05
    assert rest["relative_spread"] < 0.05


@pytest.mark.slow
def test_balance_at_the_cycle_amplitude_gives_back_its_gearing(cycle):
    """The two Newton problems on one balance k N(A, w; k) V(j w) = 1: `limit_cycle`
    solved (A, w) at gearing 1.79 (`cycle`), `balance_at` solves (k, w) at that A, started
    5 % off in k and 2 % off in w and with a tolerance 100 times tighter; both must name
    the same (k, A, w)."""
    lc = cycle.lc
    assert lc.converged
    at = cycle.loop.balance_at(0.95 * 1.79, lc.amplitude_mps2, 1.02 * lc.frequency_hz,
                               closed.NewtonOptions(tol=1e-8))
    assert at.converged
    assert at.gain == pytest.approx(1.79, rel=1e-4)
    assert at.frequency_hz == pytest.approx(lc.frequency_hz, rel=1e-4)
    assert at.stick_amplitude_rad == pytest.approx(lc.stick_amplitude_rad, rel=1e-4)
