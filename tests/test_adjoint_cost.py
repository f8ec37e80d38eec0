"""J and its gradient by top-level calls of the integrator and its adjoint integrator
(`activations.graph.adjoint_cost`) are the MX graph's numbers, and a failed solve raises
without CasADi's dump of the failing inner call's inputs on stderr."""
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.activations.graph import adjoint_cost
from pilotbdft.analysis.activations.optimize import CostFunction
from pilotbdft.analysis.compiled import free_integrator
from pilotbdft.pilot.assembly import build_pilot_model


@pytest.fixture(scope="module")
def pilot():
    return build_pilot_model()


def _mx_graph(F, w, x0, c):
    """The formulation adjoint_cost replaces: one MX function of J and CasADi's gradient."""
    p = ca.MX.sym("p", F.size1_in("p") - c.numel())
    J = ca.dot(w, F(x0=x0, p=ca.vertcat(p, c))["qf"])
    return ca.Function("J_grad", [p], [J, ca.gradient(J, p)])


def test_the_pilots_cost_and_gradient_equal_the_mx_graphs(pilot):
    cost = CostFunction(pilot, kp=0.5, alpha=1.0, T=0.5)
    graph = cost.graph
    F, x0, c = graph._integrator()
    pv = cost.params(np.full(16, 0.05))
    J0, g0 = (np.array(v).ravel() for v in _mx_graph(F, graph.w, x0, c)(pv))
    n = graph.eq.p.numel()
    J1, g1 = (np.array(v).ravel() for v in adjoint_cost(F, graph.w, n, lambda p: (x0, ca.vertcat(p, c)))(pv))
    np.testing.assert_allclose(J1, J0, rtol=1e-12)
    np.testing.assert_allclose(g1, g0, rtol=1e-9, atol=1e-12 * np.max(np.abs(g0)))
    assert np.max(np.abs(g0[cost.sa])) > 0   # the a0 directions the optimiser uses


def _stiff_toy(max_num_steps):
    t, u = ca.SX.sym("t"), ca.SX.sym("u")
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    eq = SimpleNamespace(t=t, x=x, u=u, p=p, xdot=ca.vertcat(x[1], -p[0] * x[0] - p[1] * x[1]))
    return free_integrator(eq, [0.0, 50.0], 1e-10, 1e-12, quadrature=x[0] ** 2,
                           max_num_steps=max_num_steps)


def test_the_toys_gradient_is_analytic_and_a_failed_solve_prints_no_inputs(capfd):
    """x'' + k x = 0 from x = 1, x' = 0: x = cos(w t), w = sqrt(k), and J = int_0^T x^2 dt
    = T/2 + sin(2 w T) / (4 w), so dJ/dk = (T cos(2 w T) / (2 w) - sin(2 w T) / (4 w^2))
    / (2 w). Then with 20 steps allowed both paths fail: the MX graph's inner call prints
    its inputs ("Input 0 (x0)") on stderr, the top-level calls do not."""
    T, k = 50.0, 4.0
    w_ = np.sqrt(k)
    F = _stiff_toy(100000)
    w = ca.DM([1.0])
    J, g = adjoint_cost(F, w, 1, lambda k: ([1.0, 0.0], ca.vertcat(k, 0.0)))(k)
    assert float(J) == pytest.approx(T / 2 + np.sin(2 * w_ * T) / (4 * w_), rel=1e-6)
    exact = (T * np.cos(2 * w_ * T) / (2 * w_) - np.sin(2 * w_ * T) / (4 * w_ ** 2)) / (2 * w_)
    assert float(g) == pytest.approx(exact, rel=1e-5)   # the quadrature's accuracy: J to ~1e-7
    capfd.readouterr()

    F = _stiff_toy(20)
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        _mx_graph(F, w, ca.DM([1.0, 0.0]), ca.DM([0.0]))(k)
    nested = capfd.readouterr().err
    assert "Input 0 (x0)" in nested            # CasADi's dump, which the check below looks for
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        adjoint_cost(F, w, 1, lambda k: ([1.0, 0.0], ca.vertcat(k, 0.0)))(k)
    assert "Input 0" not in capfd.readouterr().err
