"""Redundant-state elimination (bondgraph/reduction.py) against independent references:
a bond graph whose invariant is known by hand (two springs on one 1-junction integrate
the same flow), the rank of the Jacobians (the common left null space of df/dx and df/du
at random points: computed without the rate samples the reduction uses), and the
trajectories of the full equations integrated by SciPy (reduced and full must agree to
integrator tolerance). A model without invariants (series RLC) eliminates nothing."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from pilotbdft.bondgraph import C, I, One, R, Se, Model, generate
from pilotbdft.bondgraph.reduction import linear_invariants, reduce_states


def two_springs(k1=40.0, k2=10.0, m_=2.0, c=0.7):
    """Mass, damper and two springs on one 1-junction under a constant force: both
    springs integrate the mass velocity, so q1 - q2 is conserved."""
    m = Model("two_springs")
    j = m.add(One("v"))
    m.bond(m.add(Se("F", 3.0)), j)
    m.bond(j, m.add(I("mass", m_)))
    m.bond(j, m.add(R("damper", c)))
    m.bond(j, m.add(C("spring1", k1)))
    m.bond(j, m.add(C("spring2", k2)))
    return m


def jacobian_invariant_count(eq, p, x_ref, points=3, seed=7):
    """Number of constant w with w^T [df/dx, df/du] = 0 at several random points: the
    linear invariants seen through the Jacobians alone."""
    J = ca.Function("J", [eq.t, eq.x, eq.u, eq.p],
                    [ca.jacobian(eq.xdot, eq.x), ca.jacobian(eq.xdot, eq.u)])
    rng = np.random.default_rng(seed)
    blocks = []
    scale = np.maximum(np.abs(x_ref), 0.1 * np.abs(x_ref).max())
    for _ in range(points):
        x = x_ref + 0.05 * scale * rng.standard_normal(x_ref.size)
        a, b = J(rng.random(), x, rng.standard_normal(eq.u.numel()), p)
        blocks += [np.array(a), np.array(b)]
    M = np.hstack(blocks)
    M = M / np.maximum(np.linalg.norm(M, axis=1), 1e-300)[:, None]
    s = sla.svdvals(M)
    return int(np.sum(s < 1e-10 * s[0]))


def _trajectories(eq, red, x0, p, t_end, u_of_t, rtol=1e-11):
    """Full and reduced trajectories (SciPy DOP853), the reduced one expanded to full."""
    f, fr = eq.function(), red.function()
    pr = red.parameters(p, x0)
    t = np.linspace(0.0, t_end, 41)
    full = solve_ivp(lambda t_, x: np.array(f(t_, x, u_of_t(t_), p)).ravel(), (0, t_end), x0,
                     method="DOP853", t_eval=t, rtol=rtol, atol=rtol * 1e-2)
    redu = solve_ivp(lambda t_, x: np.array(fr(t_, x, u_of_t(t_), pr)).ravel(), (0, t_end),
                     red.reduce_state(x0), method="DOP853", t_eval=t, rtol=rtol, atol=rtol * 1e-2)
    return full.y, red.expand_state(redu.y, pr)


def test_known_invariant_of_two_springs_on_one_junction():
    eq = generate(two_springs())
    inv = linear_invariants(eq)
    assert inv.count == 1 == jacobian_invariant_count(eq, eq.p_default, eq.x0 + 0.1)
    q1, q2 = eq.state_slices["spring1"].start, eq.state_slices["spring2"].start
    # the relation found is q_a - q_b = const: one spring eliminated with coefficient -1
    assert set(inv.eliminated.tolist()) <= {q1, q2}
    other = q1 if inv.eliminated[0] == q2 else q2
    expected = np.zeros(eq.nx - 1)
    expected[list(inv.kept).index(other)] = -1.0
    np.testing.assert_allclose(inv.M[0], expected, atol=1e-12)


def test_two_springs_reduced_trajectory_equals_full():
    eq = generate(two_springs())
    red = reduce_states(eq)
    assert red.nx == eq.nx - 1
    x0 = np.zeros(eq.nx)
    x0[eq.state_slices["spring1"]] = 0.03     # pre-strained: the conserved value is not 0
    x0[eq.state_slices["spring2"]] = -0.05
    x0[eq.state_slices["mass"]] = 0.4
    full, back = _trajectories(eq, red, x0, eq.p_default, 4.0, lambda t: np.zeros(0))
    np.testing.assert_allclose(back, full, atol=1e-9 * np.abs(full).max())
    # and the conserved difference is what the hand analysis says
    np.testing.assert_allclose(full[eq.state_slices["spring1"].start]
                               - full[eq.state_slices["spring2"].start], 0.08, atol=1e-10)


def test_model_without_invariants_is_left_alone():
    m = Model("rlc")
    j = m.add(One("i"))
    m.bond(m.add(Se("E", 3.0)), j)
    m.bond(j, m.add(I("L", 0.5)))
    m.bond(j, m.add(R("R", 0.5)))
    m.bond(j, m.add(C("C", 5.0)))
    eq = generate(m)
    red = reduce_states(eq)
    assert red.invariants.count == 0 and red.nx == eq.nx
    assert jacobian_invariant_count(eq, eq.p_default, eq.x0 + 0.1) == 0


@pytest.fixture(scope="module")
def pilot():
    from pilotbdft.analysis.equilibrium import settle
    from pilotbdft.analysis.operating import reflex_params
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model()
    eq = pm.equations()
    values = dict(alpha=1.0, kp=0.5, kv=0.0, a0=np.full(len(pm.muscles), 0.05))
    pv = reflex_params(pm, eq.param_vector(values))
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    return pm, eq, pv, x_eq


def test_pilot_invariants_match_jacobian_rank(pilot):
    """Every linear invariant of the pilot model is found (muscle path vectors that are
    affine combinations of other points' velocities, body positions, the pivot spring),
    and nothing else: the count equals the common left null space of its Jacobians."""
    _, eq, pv, x_eq = pilot
    red = reduce_states(eq, pv, x_eq)
    assert red.invariants.count == jacobian_invariant_count(eq, pv, x_eq)
    assert red.invariants.count > 0 and red.invariants.residual < 1e-10
    np.testing.assert_allclose(red.expand_state(red.reduce_state(x_eq), red.parameters(pv, x_eq)),
                               x_eq, atol=1e-13)


def test_pilot_reduced_trajectory_equals_full(pilot):
    """Released from a displaced state under lateral airframe acceleration, the reduced
    and full pilot models follow the same trajectory (CVODES, rtol 1e-10)."""
    pm, eq, pv, x_eq = pilot
    red = reduce_states(eq, pv, x_eq)
    x0 = x_eq.copy()
    x0[eq.state_slices[pm.stick_state]] += 0.01
    u = np.zeros(eq.u.numel())
    u[eq.input_slices["airframe_accel"]] = [0.0, 2.0, 0.0][:eq.input_slices["airframe_accel"].stop
                                                           - eq.input_slices["airframe_accel"].start]
    grid = list(np.linspace(0.01, 0.2, 20))

    def run(e, x, p):
        ode = ca.substitute(e.xdot, e.u, ca.DM(u))
        F = ca.integrator("i", "cvodes", {"x": e.x, "p": e.p, "t": e.t, "ode": ode}, 0.0, grid,
                          {"abstol": 1e-12, "reltol": 1e-10})
        return np.array(F(x0=x, p=p)["xf"])
    full = run(eq, x0, pv)
    pr = red.parameters(pv, x0)
    back = red.expand_state(run(red, red.reduce_state(x0), pr), pr)
    scale = np.maximum(np.abs(full).max(axis=1, keepdims=True), 1e-3)
    assert np.max(np.abs(back - full) / scale) < 1e-6
