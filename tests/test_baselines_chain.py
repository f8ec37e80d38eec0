"""Physics checks of the NumPy mass-spring-damper chain baseline.

``benchmarks/baselines.py`` is loaded from the repository root (the
``benchmarks`` folder is not an installed package).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.baselines import (  # noqa: E402
    DAMPING,
    FORCE_FREQ_HZ,
    MASS,
    STIFFNESS,
    chain_energy,
    chain_jacobian,
    chain_rhs_numpy,
    chain_total_momentum,
    chain_x0,
    scipy_chain_simulate,
)

N = 8


def _random_state(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=2 * n - 1)


def test_shapes_and_zero_state():
    f = chain_rhs_numpy(20)
    x0 = chain_x0(20)
    assert x0.shape == (39,)
    assert np.all(x0 == 0)
    dx = f(0.25, x0)  # F(0.25) = 1 on mass 0 only
    expected = np.zeros(39)
    expected[0] = 1.0
    np.testing.assert_allclose(dx, expected, atol=1e-15)


def test_two_mass_equations_by_hand():
    m, k, c = MASS, STIFFNESS, DAMPING
    f = chain_rhs_numpy(2)
    p0, p1, q = 0.3, -0.2, 0.05
    t = 0.1
    s = k * q + c * (p0 / m - p1 / m)
    F = np.sin(2 * np.pi * FORCE_FREQ_HZ * t)
    np.testing.assert_allclose(f(t, np.array([p0, p1, q])), [F - s, s, p0 / m - p1 / m])


@pytest.mark.parametrize("n", [1, 2, 5, 20])
def test_jacobian_matches_finite_differences(n):
    f = chain_rhs_numpy(n, force=None)
    x = _random_state(n)
    J = chain_jacobian(n)
    eps = 1e-6
    Jfd = np.column_stack(
        [(f(0.0, x + eps * e) - f(0.0, x - eps * e)) / (2 * eps) for e in np.eye(2 * n - 1)]
    )
    np.testing.assert_allclose(J, Jfd, atol=1e-7)


def test_power_balance_exact():
    """dE/dt = F v_0 - c sum(dv^2) at any state (algebraic identity)."""
    n = N
    for seed in range(5):
        x = _random_state(n, seed)
        t = 0.137 * seed
        dx = chain_rhs_numpy(n)(t, x)
        grad_e = np.concatenate([x[:n] / MASS, STIFFNESS * x[n:]])
        v = x[:n] / MASS
        expected = np.sin(2 * np.pi * FORCE_FREQ_HZ * t) * v[0] - DAMPING * np.sum(np.diff(v) ** 2)
        assert grad_e @ dx == pytest.approx(expected, rel=1e-12, abs=1e-12)
        # free, undamped chain: dE/dt = 0 and d(sum p)/dt = 0 exactly
        dx_free = chain_rhs_numpy(n, c=0.0, force=None)(t, x)
        assert abs(grad_e @ dx_free) < 1e-12 * max(1.0, np.abs(grad_e).sum())
        assert abs(np.sum(dx_free[:n])) < 1e-12


def test_energy_and_momentum_conserved_free_undamped_chain():
    n = N
    f = chain_rhs_numpy(n, c=0.0, force=None)
    x0 = _random_state(n, seed=42)
    t_eval = np.linspace(0.0, 10.0, 201)
    sol = solve_ivp(f, (0, 10), x0, method="DOP853", t_eval=t_eval, rtol=1e-11, atol=1e-12)
    assert sol.success
    e = chain_energy(sol.y, n)
    rel_drift = np.max(np.abs(e - e[0])) / e[0]
    assert rel_drift < 1e-6
    p_tot = chain_total_momentum(sol.y, n)
    np.testing.assert_allclose(p_tot, p_tot[0], rtol=0, atol=1e-9)


def test_energy_conserved_with_bdf_at_benchmark_tolerance_scale():
    """Same free chain through BDF (the baseline integrator), tighter tol."""
    n = N
    f = chain_rhs_numpy(n, c=0.0, force=None)
    x0 = _random_state(n, seed=7)
    sol = solve_ivp(
        f, (0, 10), x0, method="BDF", jac=chain_jacobian(n, c=0.0), rtol=1e-10, atol=1e-12
    )
    assert sol.success
    e = chain_energy(sol.y, n)
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-6


def test_momentum_equals_force_impulse_benchmark_run():
    """Benchmark run (damped, forced): sum p(t) = int_0^t F = (1-cos wt)/w."""
    n = 10
    t, x, wall = scipy_chain_simulate(n)
    assert x.shape == (2 * n - 1, 1001)
    assert wall > 0
    w = 2 * np.pi * FORCE_FREQ_HZ
    impulse = (1 - np.cos(w * t)) / w
    np.testing.assert_allclose(chain_total_momentum(x, n), impulse, atol=1e-5)


def test_bgt_equations_match_numpy_rhs():
    """BondGraphTools (a test dependency) derives the same linear system."""
    import sympy as sp

    from benchmarks.baselines import bgt_chain_equation_time

    n = 3
    _, n_states, relations = bgt_chain_equation_time(n, return_relations=True)
    assert n_states == 2 * n - 1
    xs = sp.symbols(f"x_0:{2 * n - 1}")
    dxs = sp.symbols(f"dx_0:{2 * n - 1}")
    u = sp.Symbol("u_0")
    sol = sp.solve(relations, dxs, dict=True)[0]
    rhs = [sol[d] for d in dxs]
    J = np.array(sp.Matrix(rhs).jacobian(xs).tolist(), dtype=float)
    B = np.array(sp.Matrix(rhs).jacobian([u]).tolist(), dtype=float).ravel()
    np.testing.assert_allclose(J, chain_jacobian(n), atol=1e-12)
    np.testing.assert_allclose(B, np.eye(2 * n - 1)[0], atol=1e-12)
