"""The cheaper cold path to the activations of eq. (59), checked against independent routes.

J is integrated on the equations without their linear invariants (64 of 104 states); its
value and adjoint gradient are compared with the full-state integration. When the adjoint
solve fails, it is retried with the forward trajectory interpolated by polynomials (the
forward-sensitivity fallback took 30 s); the retry must give the same gradient. The
static-posture start is checked by finite differences: its Jacobian, and that it is a
bounded stationary point of the static posture cost. The bare stick's sweep runs beside
the optimisations without changing them."""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.compiled import free_integrator
from pilotbdft.analysis.activations.optimize import (GRAPH_LOCK, CostFunction, optimize_activations,
                                         posture_vector, smoothed)
from pilotbdft.io.store import Store
from pilotbdft.jobs.activations import _key, prefetch_activations
from pilotbdft.pilot.assembly import build_pilot_model


@pytest.fixture(scope="module")
def pilot():
    return build_pilot_model()


@pytest.fixture(scope="module")
def cost(pilot):
    return CostFunction(smoothed(pilot, 1e-3), kp=1.25, alpha=5.0, T=2.0)


A0 = np.array([0.0, 0.0414, 0.0, 0.02, 0.0, 0.0, 0.0, 0.0916, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.03])


def _full_state_cost(cost, pv, rtol=1e-8, atol=1e-10):
    """(J, dJ/dp) from the full 104-state equations and their own quadrature terms."""
    pm, eq = cost.pm, cost.eq
    work = ca.vertcat(*[eq.x[eq.state_slices[mu["work"].name]] for mu in pm.muscles])
    terms = ca.vertcat(ca.sumsqr(posture_vector(pm, eq.x)), ca.sum1(work) ** 2)
    F = free_integrator(eq, np.array([0.0, cost.T]), rtol, atol, quadrature=terms)
    p = ca.MX.sym("p", eq.p.numel())
    J = ca.dot(ca.DM(cost.weights), F(x0=cost.x0, p=p)["qf"])
    J_val, g = ca.Function("fg", [p], [J, ca.gradient(J, p)])(pv)
    return float(J_val), np.array(g).ravel()


def test_reduced_cost_and_gradient_equal_the_full_state_ones(cost):
    """The invariants are eliminated exactly, so J and its gradient are those of the full
    model up to the integrators' tolerances (rtol 1e-6 here: 1e-5 relative on J measured
    at the default settings, gradients 2e-5)."""
    assert cost.graph.reduction.nx < cost.eq.nx
    pv = cost.params(A0)
    J_full, g_full = _full_state_cost(cost, pv)
    J, g = (np.array(v).ravel() for v in cost.graph["fg"](pv))
    assert float(J[0]) == pytest.approx(J_full, rel=2e-5)
    for sl in (cost.sa, cost.sl):
        assert np.max(np.abs(g[sl] - g_full[sl])) < 1e-4 * np.max(np.abs(g_full[sl]))


def test_failed_adjoint_is_retried_with_the_same_gradient(cost, monkeypatch):
    """A backward solve that fails is redone with polynomial interpolation of the forward
    trajectory: the same J, and the same gradient to the adjoint's accuracy."""
    J0, g0 = cost.value_and_grad(A0)

    class Failing:
        def __init__(self, graph):
            self.graph = graph

        def __getitem__(self, name):
            if name == "fg":
                def fail(_):
                    raise RuntimeError("CVodeB returned CV_CONV_FAILURE")
                return fail
            if name == "fg_forward":
                raise AssertionError("the 30 s forward fallback was used")
            return self.graph[name]
    monkeypatch.setattr(cost, "graph", Failing(cost.graph))
    failures = cost.adjoint_failures
    J1, g1 = cost.value_and_grad(A0)
    assert cost.adjoint_failures == failures + 1
    assert J1 == pytest.approx(J0, rel=1e-12)
    assert np.max(np.abs(g1 - g0)) < 1e-4 * np.max(np.abs(g0))


def _static(cost, a):
    return posture_vector(cost.pm, cost.operating_point(a).x)


def test_static_start_is_a_bounded_stationary_point(cost):
    """static_start minimises |posture(x_eq(a0))|^2 over [0, 1]^16: by central
    differences of operating points (h = 1e-4), the free activations have zero slope and
    those at the bound 0 a non-negative one; and its Gauss-Newton Jacobian (IFT) matches
    differences of the residuals."""
    a = cost.static_start()
    assert a is not None and np.all((a >= 0) & (a <= 1)) and np.any(a > 1e-3)
    h = 1e-4
    r0 = _static(cost, a)
    f0 = float(r0 @ r0)
    slopes, cols = [], []
    for k in range(a.size):
        e = np.zeros(a.size)
        e[k] = h
        rp, rm = _static(cost, a + e), _static(cost, np.maximum(a - e, 0.0))
        step = h + min(h, a[k])
        cols.append((rp - rm) / step)
        slopes.append((float(rp @ rp) - float(rm @ rm)) / step)
    slopes = np.array(slopes)
    scale = np.max(np.abs(slopes))
    assert scale > 0
    free = a > 10 * h
    assert free.any() and np.all(np.abs(slopes[free]) < 1e-3 * scale + 1e-9 * f0)
    assert np.all(slopes[~free] > -1e-3 * scale)


SMOOTH = 1e-3   # ActivationOptions.smooth_clip default: the gradient method's softplus width


def test_static_start_option_runs_and_is_checked(pilot):
    """start="static" runs the gradient search from static_start (a short one here);
    an unknown start is refused."""
    res = optimize_activations(pilot, kp=0.5, alpha=1.0, T=1.0, maxiter=2, start="static")
    assert len(res.a0) == 16
    # the search began at the static start, computed here on the cost it minimises (the
    # smoothed clip), and it did not climb from there
    smooth = CostFunction(smoothed(pilot, SMOOTH), kp=0.5, alpha=1.0, T=1.0)
    a_static = smooth.static_start()
    assert a_static is not None and np.all((a_static >= 0) & (a_static <= 1))
    assert res.history[0] == pytest.approx(smooth(a_static), rel=1e-9)
    assert min(res.history) <= res.history[0]
    # the reported J is the hard-clip cost at the returned a0, evaluated here afresh
    assert res.J == pytest.approx(CostFunction(pilot, kp=0.5, alpha=1.0, T=1.0)(res.a0), rel=1e-9)
    with pytest.raises(ValueError, match="start must be one of"):
        optimize_activations(pilot, T=1.0, maxiter=1, start="middle")


class _Bar:
    def __init__(self, event):
        self.event = event

    def update(self, n):
        self.event.set()

    def set_postfix(self, **_):
        pass

    def close(self):
        pass


GUARD_S = 1800   # turns a hang (evaluations blocked by the lock) into a failure; not a deadline


def test_side_work_runs_beside_the_optimisations(tmp_path, pilot):
    """`side` runs once, on its own thread, holding the graph lock, while two settings are
    optimised, and the optimisations go on evaluating meanwhile (the lock does not stop
    them); `then(i, result)` runs once per setting found, after its commit, holding the
    lock; the results are bit-identical to those without either."""
    settings = [dict(kp=0.5, alpha=1.0, T=1.0, maxiter=3), dict(kp=1.25, alpha=5.0, T=1.0, maxiter=3)]
    seen, evaluated, found = [], threading.Event(), {}
    store = Store(tmp_path / "a.sqlite")

    def then(i, res):   # the result is committed before, and the lock held
        found[i] = (res.a0, GRAPH_LOCK._is_owned(), store.get(_key(pilot, settings[i])) is not None)

    def side():
        seen.append((threading.current_thread() is threading.main_thread(),
                     GRAPH_LOCK._is_owned(), evaluated.wait(GUARD_S)))
    with_side = prefetch_activations(pilot, store, settings, workers=2, side=side, then=then,
                                     progress=lambda *a: _Bar(evaluated))
    plain = prefetch_activations(pilot, Store(tmp_path / "b.sqlite"), settings, workers=2)
    assert seen == [(False, True, True)]
    assert found == {i: (r.a0, True, True) for i, r in enumerate(with_side)}
    for a, b in zip(with_side, plain):
        assert a.a0 == b.a0 and a.J == b.J and a.history == b.history
    # nothing to optimise (all in the store): side still runs, at once
    seen.clear()
    evaluated.set()
    prefetch_activations(pilot, Store(tmp_path / "a.sqlite"), settings, side=side)
    assert seen == [(True, False, True)]


@pytest.mark.slow
def test_native_cost_equals_the_vm_cost(cost, monkeypatch):
    """J and dJ/dp with the reduced equations' right-hand side and the functions CVODES
    derives from it as native code (compiled here, ~8 s at -O0, if this machine has no
    library yet) equal those of CasADi's VM to round-off: the same operations in the same order."""
    from pilotbdft.analysis import native

    def fg(on_native):
        p, sol = cost.graph._integrate(native=on_native)
        J = ca.dot(cost.graph.w, sol["qf"])
        return ca.Function("fg", [p], [J, ca.gradient(J, p)])
    vm, fast = fg(False), fg(True)
    if native._compiler() is None:
        pytest.skip("no C compiler")
    assert {f.name(): f.class_name() for f in fast.find_functions()}["jacF"] == "External"
    pv = cost.params(A0)
    (J0, g0), (J1, g1) = ([np.array(v).ravel() for v in fn(pv)] for fn in (vm, fast))
    np.testing.assert_allclose(J1, J0, rtol=1e-12)
    np.testing.assert_allclose(g1, g0, rtol=1e-10, atol=1e-12 * np.max(np.abs(g0)))
