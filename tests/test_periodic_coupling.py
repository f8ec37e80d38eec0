"""The coupled harmonic-balance step (analysis/periodic_coupling.py), checked against
independent constructions: a dense solve of the same linear system whose P0 U columns come
from the problem's own base step (not from the step's impulse-response algebra), the exact
Newton step of the discrete AFT residual by central differences (Duffing, where the dynamic
modes span everything), and converged orbits with and without the coupling (the coupling
changes the path, not the solution the residual tolerance defines)."""
from __future__ import annotations

import numpy as np
import pytest

from pilotbdft.analysis.steady.marching import fit_harmonic
from pilotbdft.analysis.steady.periodic import PeriodicProblem
from test_periodic import _duffing, _pendulum


def _problem(kind, amp):
    if kind == "duffing":
        eq, p = _duffing()
        return PeriodicProblem(eq, np.zeros(2), p, amp, axis=0, output_index=0)
    eq, p = _pendulum()   # a zero eigenvalue (c^2 + s^2 = 1) and the leaf pin
    return PeriodicProblem(eq, np.array([1.0, 0.0, 0.0]), p, amp, axis=0, output_index=1)


def _prepared(prob, freq, N=16):
    """The problem's coupling prepared exactly (Jacobian at all N instants) at the
    linearised start; returns (w, X)."""
    w = 2 * np.pi * freq
    X = prob._initial(w, N)
    prob.coupling.points = N
    prob.coupling.prepare(X, w)
    return w, X


def _base_step(prob, B, w, gap):
    """P0 applied to the right-hand side B (rfft / N, harmonics 0..H) with pin gap `gap`,
    by the problem's own base step (`_update` with the coupling detached)."""
    N = 2 * (B.shape[1] - 1)
    active, prob.coupling.active = prob.coupling.active, False
    try:
        R = -B.copy()
        R[:, N // 2:] = 0.0
        return prob._update(R, B[:, 0], np.zeros((prob.n, N)), w, N // 2 - 1, gap)
    finally:
        prob.coupling.active = active


@pytest.mark.parametrize("kind", ["duffing", "pendulum"])
def test_woodbury_step_equals_the_dense_solve(kind):
    """step(z) = (I - P0 U C)^-1 z, with P0 U assembled column by column from the base
    step (a time impulse U_a at instant j: its harmonics, the resolvent, the pinned mean),
    to round-off."""
    prob = _problem(kind, 5.0)
    c = prob.coupling
    w, X = _prepared(prob, 0.9)
    n, N, r = prob.n, X.shape[1], c.rank
    assert r == 2                                  # both models: one oscillatory mode
    cols = []
    for j in range(N):
        for a in range(r):
            Y = np.zeros((n, N))
            Y[:, j] = c.U[:, a]
            cols.append(_base_step(prob, np.fft.rfft(Y, axis=1) / N, w,
                                   np.zeros(prob.W.shape[1])).ravel())
    P0U = np.array(cols).T
    UC = np.zeros((N * r, n * N))
    for i in range(N):                             # C(t_i) z(t_i) at row block i
        UC[i * r:(i + 1) * r, i::N] = c.C[i]
    rng = np.random.default_rng(3)
    B = np.fft.rfft(rng.standard_normal((n, N)), axis=1) / N
    z = _base_step(prob, B, w, rng.standard_normal(prob.W.shape[1]))   # a base step
    dense = np.linalg.solve(np.eye(n * N) - P0U @ UC, z.ravel()).reshape(n, N)
    assert np.max(np.abs(c.step(z) - dense)) < 1e-10 * np.max(np.abs(dense))


def test_duffing_step_is_the_newton_step_of_the_discrete_residual():
    """Duffing's A is regular, so its dynamic modes span every state and the coupled step
    is the full Newton step of the AFT residual R(X) (harmonics 0..H on N instants). Its
    Jacobian by central differences (the cubic makes them exact up to h^2 terms that
    are far below 1e-7 here) must give the same step."""
    prob = _problem("duffing", 2.0)
    w, X = _prepared(prob, 0.7)
    n, N = X.shape
    H = N // 2 - 1

    def rvec(Xs):
        R = prob._residual(Xs, w, N)[0]
        return np.concatenate([R[:, 0].real, R[:, 1:H + 1].real.ravel(),
                               R[:, 1:H + 1].imag.ravel()])
    t = np.arange(N) / N
    basis = []   # state m, mean / cos / sin of harmonics 1..H (no Nyquist)
    for m in range(n):
        for wave in [np.ones(N)] + [f(2 * np.pi * k * t) for f in (np.cos, np.sin)
                                    for k in range(1, H + 1)]:
            e = np.zeros((n, N))
            e[m] = wave
            basis.append(e)
    h = 1e-6 * np.max(np.abs(X))
    Jac = np.array([(rvec(X + h * e) - rvec(X - h * e)) / (2 * h) for e in basis]).T
    newton = np.tensordot(np.linalg.solve(Jac, -rvec(X)), np.array(basis), axes=1)
    R, F0, Xk, _, _ = prob._residual(X, w, N)
    step = prob._update(R, F0, X, w, H, np.zeros(0))
    assert np.max(np.abs(step - newton)) < 1e-6 * np.max(np.abs(newton))


@pytest.mark.parametrize("amp, freq", [(0.2, 1.0), (2.0, 0.7), (5.0, 0.7)])
def test_duffing_fewer_iterations_same_orbit(amp, freq):
    """Near and below the resonance (1 Hz; cubic up to ~40 % of the spring at 2 m/s^2) the
    equilibrium's Jacobian contracts slowly and the orbit's Jacobian couples the harmonics:
    the coupled step must need at most half the iterations and reach the same orbit (gain
    and phase within 1e-9, both solved to a residual of 1e-11)."""
    sols = {}
    for coupled in (False, True):
        prob = PeriodicProblem(*_duffing_args(), amp, axis=0, output_index=0, coupled=coupled)
        sols[coupled] = prob.solve(freq, tol=1e-11, harmonic_tol=1e-10, n_max=512)
        assert sols[coupled].converged
    assert sols[True].iterations <= sols[False].iterations / 2
    h0, h1 = (fit_harmonic(s.tau, s.theta, amp) for s in (sols[False], sols[True]))
    assert h1.gain == pytest.approx(h0.gain, rel=1e-9)
    assert h1.phase_deg == pytest.approx(h0.phase_deg, abs=1e-7)


def test_duffing_at_the_resonance_converges_only_coupled():
    """At 2 m/s^2 and 1 Hz the base iteration does not converge (its contraction exceeds
    1); the coupled one does, to an orbit whose residual is below the tolerance."""
    base = PeriodicProblem(*_duffing_args(), 2.0, axis=0, output_index=0, coupled=False)
    coupled = PeriodicProblem(*_duffing_args(), 2.0, axis=0, output_index=0)
    assert not base.solve(1.0, tol=1e-11, harmonic_tol=1e-10, n_max=512).converged
    sol = coupled.solve(1.0, tol=1e-11, harmonic_tol=1e-10, n_max=512)
    assert sol.converged and sol.change <= 1e-11


def _duffing_args():
    eq, p = _duffing()
    return eq, np.zeros(2), p
