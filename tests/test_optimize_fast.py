"""The fast path to the activations of eq. (59) finds the same optimum as the nested one.

The operating point is now solved by Gauss-Newton on the configuration manifold and
dl_op/da0 by the implicit-function theorem on its 7 x 7 force balance (instead of a free
response and a null-space solve on the 104 states), the CasADi graphs are built once per
model and process, and settings are optimised on parallel threads. Checked here against
independent routes: the free response, central differences, the full-state sensitivity,
the serial run, and finite differences of J at the optimum."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.operating import (equilibrium_sensitivity, lengths_sensitivity,
                                          operating_point)
from pilotbdft.analysis.activations.optimize import CostFunction, optimize_activations, smoothed
from pilotbdft.io.store import Store
from pilotbdft.jobs.activations import prefetch_activations
from pilotbdft.pilot.assembly import build_pilot_model

FTOL = 1e-12   # L-BFGS-B's ftol in optimize_activations: it stops once J falls by < FTOL max(J, 1)


@pytest.fixture(scope="module")
def pilot():
    return build_pilot_model()


def _reflex_off(eq, p):
    p = np.array(p, float)
    p[eq.param_slices["kp"]] = p[eq.param_slices["kv"]] = 0.0
    return p


def test_operating_point_by_newton_is_the_free_response_rest(pilot):
    """l_op from Gauss-Newton on the manifold equals the muscle lengths at the end of a
    free response of the reflex-off model (the old route; it stops at state rates < 1e-6,
    so its lengths are off by about rate x the slowest time constant, < 1 s: 1e-6 m)."""
    eq = pilot.equations()
    p = eq.param_vector({"a0": np.linspace(0.02, 0.2, 16), "kp": 0.5})
    op = operating_point(pilot, p)
    x_free, rate = settle(eq, _reflex_off(eq, p), eq.state_vector(pilot.initial_state(0.0)))
    assert rate < 1e-6 and op.z is not None
    assert np.max(np.abs(op.l_op - pilot.muscle_lengths(x_free))) < 1e-6


def test_operating_point_from_the_reference_pose_needs_no_free_response(pilot, monkeypatch):
    """a0 = 0 from the reference pose (the first operating point of every optimisation):
    Gauss-Newton's line search crawls along the arm's soft swivel, Levenberg-Marquardt
    takes over and reaches rest (rates < 1e-10) without the free response; its
    configuration is the one the free response comes to rest in (settled to rates < 1e-12:
    z within ~rate x slowest time constant)."""
    import pilotbdft.analysis.operating as operating
    from pilotbdft.pilot.configuration import configuration_of
    eq = pilot.equations()
    p = eq.param_vector({"a0": np.zeros(16), "kp": 0.5})
    x0 = eq.state_vector(pilot.initial_state(0.0))
    x_free, rate = settle(eq, _reflex_off(eq, p), x0, tol=1e-12, max_rounds=10)

    def no_settle(*_, **__):
        raise AssertionError("fell back to the free response")
    monkeypatch.setattr(operating, "settle", no_settle)
    op = operating_point(pilot, p)
    assert op.rate < 1e-9 and op.z is not None
    assert np.max(np.abs(op.z - configuration_of(pilot, x_free))) < 1e-8
    assert np.max(np.abs(op.l_op - pilot.muscle_lengths(x_free))) < 1e-9


def test_lengths_sensitivity_against_differences_and_the_full_state(pilot):
    """dl_op/da0 on the manifold vs central differences of operating points (h = 1e-3,
    truncation ~h^2 l''' ~ 1e-7 m per unit a0, as in test_reflex) and vs the full-state
    implicit-function theorem with the conserved quantities held (a second formalism)."""
    eq = pilot.equations()
    a0 = np.linspace(0.02, 0.2, 16)
    op = operating_point(pilot, eq.param_vector({"a0": a0, "kp": 0.5}))
    D = lengths_sensitivity(pilot, op)
    S = equilibrium_sensitivity(eq, op.x, _reflex_off(eq, op.p), "a0")
    D_full = np.array([op.x[eq.state_slices[mu["PE"].name]] / op.l_op[i] @ S[eq.state_slices[mu["PE"].name]]
                       for i, mu in enumerate(pilot.muscles)])
    h = 1e-3
    for k in (1, 7, 13):
        e = np.zeros(16)
        e[k] = h
        lp, lm = (operating_point(pilot, eq.param_vector({"a0": a0 + s * e, "kp": 0.5}), op.x).l_op
                  for s in (1, -1))
        fd = (lp - lm) / (2 * h)
        assert np.max(np.abs(fd)) > 1e-3
        assert np.max(np.abs(D[:, k] - fd)) < 1e-3 * np.max(np.abs(fd))
    assert np.max(np.abs(D - D_full)) < 1e-3 * np.max(np.abs(D))


def test_parallel_settings_equal_serial_ones(tmp_path, pilot):
    """Two settings optimised at once on two threads (own function copies each) give
    bit-identical results to the same optimisations run one after the other."""
    settings = [dict(kp=0.5, alpha=1.0, T=1.0, maxiter=3), dict(kp=1.25, alpha=5.0, T=1.0, maxiter=3)]
    par = prefetch_activations(pilot, Store(tmp_path / "a.sqlite"), settings, workers=2)
    ser = [optimize_activations(pilot, slot=i, **s) for i, s in enumerate(settings)]
    for a, b in zip(par, ser):
        assert a.a0 == b.a0 and a.J == b.J and a.history == b.history
    again = prefetch_activations(pilot, Store(tmp_path / "a.sqlite"), settings)   # from the store
    assert [dataclasses.asdict(r)["a0"] for r in again] == [r.a0 for r in par]


def _free_hessian(cost, a, free, h=1e-4):
    """The Hessian of J restricted to the free activations, by central differences of
    the exact gradient."""
    H = np.zeros((len(free), len(free)))
    for j, k in enumerate(free):
        e = np.zeros(a.size)
        e[k] = h
        H[:, j] = (cost.value_and_grad(a + e)[1][free] - cost.value_and_grad(a - e)[1][free]) / (2 * h)
    return 0.5 * (H + H.T)


@pytest.mark.slow
def test_gradient_optimum_is_stationary_by_finite_differences(pilot):
    """kp = 0.5, alpha = 1: the gradient method's a0 is a constrained minimum of the cost it
    minimises (the smoothed-clip J), checked without the adjoint gradient: central
    differences of J itself vanish on the free activations (to the differencing error,
    h = 1e-4 with the integrator's rtol 1e-6: ~1e-6 J / h, against a gradient scale of
    J / max a ~ 0.3), one-sided differences at clipped activations (a = 0) do not
    decrease J, and no seeded random feasible step of 1e-3 lowers J. The Hessian of the
    free block is positive definite. At the returned operating point the reflex-on model
    is at rest and a = a0. (Replaces a comparison with numbers from commit 8bcb31b.)"""
    res = optimize_activations(pilot, kp=0.5, alpha=1.0)
    a = np.array(res.a0)
    free = np.flatnonzero(a > 1e-6)
    clipped = np.flatnonzero(a <= 1e-6)
    assert 0 < free.size < a.size
    cost = CostFunction(smoothed(pilot, 1e-3), kp=0.5, alpha=1.0)
    J0, h = cost(a), 1e-4
    scale = J0 / np.max(a)
    noise = 1e-6 * J0 / h
    for k in free:
        e = np.zeros(a.size)
        e[k] = h
        g = (cost(a + e) - cost(a - e)) / (2 * h)
        assert abs(g) < 10 * noise + 1e-3 * scale, (k, g)
    for k in clipped:
        e = np.zeros(a.size)
        e[k] = h
        assert cost(a + e) - J0 > -10 * 1e-6 * J0, k
    rng = np.random.default_rng(33)
    for _ in range(8):
        step = 1e-3 * rng.standard_normal(a.size)
        assert cost(np.maximum(a + step, 0.0)) > J0 - 10 * 1e-6 * J0
    lam = np.linalg.eigvalsh(_free_hessian(cost, a, free))
    assert lam[0] > 0                                        # a strict local minimum
    # the equilibrium at the returned operating point, with the reflex on
    eq = pilot.equations()
    op = operating_point(pilot, eq.param_vector({"a0": a, "kp": 0.5, "alpha": 1.0}))
    assert res.operating["equilibrium_max_rate"] < 1e-8 and op.rate < 1e-8
    np.testing.assert_allclose(res.operating["l_op_m"], op.l_op, rtol=0, atol=1e-12)
    np.testing.assert_allclose(op.activations, a, rtol=0, atol=1e-9)
