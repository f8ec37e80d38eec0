"""Harmonic balance (analysis/periodic.py) and linear BDFT (analysis/linear.py), checked
against independent references: tightly converged time integration (SciPy DOP853) of a
Duffing oscillator and of a pendulum written with a redundant unit-vector state (a
nonlinear conservation law, like the model's quaternions), exp(lambda T) for a linear
oscillator, the closed-form second-order frequency response, and the pilot model's own
time-marching sweep."""
from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.steady.marching import fit_harmonic, spectrum
from pilotbdft.analysis.linear.modal import linear_bdft, modal_split, transfer
from pilotbdft.analysis.steady.periodic import PIN_DECAY, PeriodicProblem
from pilotbdft.analysis.steady.solve import periodic_sweep


def _toy(xdot_fn, nx, params=()):
    """A minimal stand-in for bondgraph Equations: x' = f(t, x, u, p), one input."""
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", nx), ca.SX.sym("u", 1)
    p = ca.SX.sym("p", max(1, len(params)))
    xdot = xdot_fn(x, u[0], p)
    f = ca.Function("toy", [t, x, u, p], [xdot])
    return SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot, input_slices={}, state_slices={},
                           nx=nx, function=lambda name="ode": f), np.array(params or [0.0], float)


def _march(rhs, x0, freq, amp, cycles, n=64):
    """Tight DOP853 integration from x0 under a = amp sin(2 pi f t); last cycle on n points."""
    T = 1.0 / freq
    t_eval = (cycles - 1) * T + np.arange(1, n + 1) * T / n
    sol = solve_ivp(lambda t, y: rhs(t, y, amp * np.sin(2 * np.pi * freq * t)), (0, t_eval[-1]),
                    x0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t_eval)
    return np.arange(1, n + 1) / n, sol.y


# --------------------------------------------------------------------------- Duffing
K, C, BETA = (2 * np.pi) ** 2, 0.6, 4000.0    # 1 Hz, zeta = 0.048, hardening cubic


def _duffing():
    return _toy(lambda x, a, p: ca.vertcat(x[1], -K * x[0] - C * x[1] - BETA * x[0] ** 3 + a), 2)


def _duffing_rhs(t, y, a):
    return [y[1], -K * y[0] - C * y[1] - BETA * y[0] ** 3 + a]


@pytest.mark.parametrize("freq", [0.4, 0.7, 2.5])
def test_duffing_against_time_integration(freq):
    """At A = 2 m/s^2 the cubic term is up to ~40 % of the spring force (3rd harmonic above
    1e-3 of the swing) away from the fold of the resonance: the first harmonic (gain, phase) and the 3rd-harmonic amplitude must
    match a DOP853 march (rtol 1e-12, 60 periods: the transient e^{-0.3 t} is below 1e-13
    of itself) to 1e-8 relative (harmonic balance converged to 1e-11)."""
    eq, p = _duffing()
    amp = 2.0
    prob = PeriodicProblem(eq, np.zeros(2), p, amp, axis=0, output_index=0)
    sol = prob.solve(freq, tol=1e-11, harmonic_tol=1e-10, n_max=512)
    assert sol.converged and sol.flag == ""
    tau, Y = _march(_duffing_rhs, [0.0, 0.0], freq, amp, cycles=int(60 * freq) + 30)
    h_ref, h = fit_harmonic(tau, Y[0], amp), fit_harmonic(sol.tau, sol.theta, amp)
    assert h.gain == pytest.approx(h_ref.gain, rel=1e-8)
    assert h.phase_deg == pytest.approx(h_ref.phase_deg, abs=1e-6)
    third_ref = spectrum(Y[0], 1)[1][3]
    third = spectrum(sol.theta[:64], 1)[1][3]
    if freq < 1.0:   # below the resonance the nonlinearity is visible
        assert third_ref > 1e-3 * np.ptp(Y[0])
    assert third == pytest.approx(third_ref, rel=1e-6)
    assert sol.harmonics_significant >= 3                  # odd harmonics 1, 3, 5 at least


def test_duffing_sweep_continuation_and_floquet():
    """A sweep through the resonance (continuation from one frequency to the next) against
    a DOP853 march of the same ODE at every frequency: first harmonic (gain to 1e-5
    relative, phase to 1e-3 deg: the sweep's default tolerances) and the Floquet
    multipliers, against the eigenvalues of the monodromy matrix of the march (central
    differences of the DOP853 period map about the marched orbit) and against Liouville's
    exact |mu_1 mu_2| = exp(trace(A) T) = exp(-C T) of the Duffing oscillator."""
    eq, p = _duffing()
    amp = 0.2
    prob = PeriodicProblem(eq, np.zeros(2), p, amp, axis=0, output_index=0)
    sols = periodic_sweep(prob, np.geomspace(0.5, 2.0, 9))
    assert len(sols) == 9
    for freq, s in sols.items():
        assert s.converged and s.stable
        T = 1.0 / freq
        tau, Y = _march(_duffing_rhs, [0.0, 0.0], freq, amp, cycles=int(60 * freq) + 30)
        h_ref, h = fit_harmonic(tau, Y[0], amp), fit_harmonic(s.tau, s.theta, amp)
        assert h.gain == pytest.approx(h_ref.gain, rel=1e-5)
        assert h.phase_deg == pytest.approx(h_ref.phase_deg, abs=1e-3)

        def period_map(y, freq=freq, T=T):
            return solve_ivp(lambda t, z: _duffing_rhs(t, z, amp * np.sin(2 * np.pi * freq * t)),
                             (0.0, T), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        y0, eps = Y[:, -1], 1e-6                 # the marched orbit at tau = 0 (= 1)
        assert np.max(np.abs(period_map(y0) - y0)) < 1e-10
        M = np.column_stack([(period_map(y0 + eps * e) - period_map(y0 - eps * e)) / (2 * eps)
                             for e in np.eye(2)])
        np.testing.assert_allclose(np.sort(np.abs(s.floquet)), np.sort(np.abs(np.linalg.eigvals(M))),
                                   rtol=1e-6)
        assert np.prod(np.abs(s.floquet)) == pytest.approx(np.exp(-C * T), rel=1e-10)
    # the cubic matters at the resonance: the orbit's gain is not the linear oscillator's
    w = 2 * np.pi
    linear_gain = 1.0 / abs(K - w ** 2 + 1j * C * w)
    assert fit_harmonic(sols[1.0].tau, sols[1.0].theta, amp).gain < 0.9 * linear_gain


def test_no_conserved_quantities_no_march(monkeypatch):
    """The Duffing oscillator conserves nothing (A is regular): the pin has no target, so
    asking for a pre-march (`pin_decay`, as the sweep does) must not march, and the orbit is
    the one found without it (the bare stick's sweep marched ~2 s of CPU for nothing)."""
    from pilotbdft.analysis.steady.pin import DriftPin
    eq, p = _duffing()
    prob = PeriodicProblem(eq, np.zeros(2), p, 0.5, axis=0, output_index=0)
    assert prob.W.shape[1] == 0 and isinstance(prob.pin, DriftPin)
    free = prob.solve(1.2, tol=1e-10)

    def no_march(*args, **kw):
        raise AssertionError("marched a model without conserved quantities")
    monkeypatch.setattr(DriftPin, "marched_state", no_march)
    pinned = prob.solve(1.2, tol=1e-10, pin_decay=PIN_DECAY)
    assert pinned.converged
    np.testing.assert_array_equal(pinned.states, free.states)


# ------------------------------------------------------------- conservation-law pinning
G_L, C_P = (2 * np.pi * 1.5) ** 2, 2.0          # pendulum, 1.5 Hz, zeta ~ 0.1


def _pendulum():
    """Angle as a unit vector (c, s) = (cos phi, sin phi): c' = -s w, s' = c w,
    w' = -G_L s - C_P w + a c. c^2 + s^2 = 1 is conserved: A has a zero eigenvalue and the
    periodic orbits form a family; the march from the equilibrium (1, 0, 0) picks one."""
    return _toy(lambda x, a, p: ca.vertcat(-x[1] * x[2], x[0] * x[2],
                                           -G_L * x[1] - C_P * x[2] + a * x[0]), 3)


def _pendulum_rhs(t, y, a):
    return [-y[1] * y[2], y[0] * y[2], -G_L * y[1] - C_P * y[2] + a * y[0]]


@pytest.mark.parametrize("freq", [0.8, 2.5])
def test_pinning_keeps_the_conserved_quantity(freq):
    """Amplitude 5 m/s^2 gives |phi| <= 0.08 rad. c^2 + s^2 stays 1 on the marched orbit.
    Pinning W^T x(0) to the equilibrium (linear) leaves an error of order phi^2 (~5e-5 in
    the gain); the second-order drift pin removes that term, leaving order phi^4 (at least
    phi^2 ~ 6e-3 times smaller): asked for 10x smaller, and the norm kept to ~phi^4. The
    exact leaf pin (default here: c^2 + s^2 is of kinematic form) keeps the norm to the
    leaf's RK4 error and matches the march to 1e-8 (the march: 30 s and 20 periods more,
    so its transient e^{-t} is below 1e-13)."""
    eq, p = _pendulum()
    amp = 5.0
    x_eq = np.array([1.0, 0.0, 0.0])
    tau, Y = _march(_pendulum_rhs, x_eq, freq, amp, cycles=int(30 * freq) + 20)
    h_ref = fit_harmonic(tau, Y[1], amp)
    errs, norms = {}, {}
    for pin in ("drift", "linear", "auto"):
        prob = PeriodicProblem(eq, x_eq, p, amp, axis=0, output_index=1, pin=pin)
        sol = prob.solve(freq, tol=1e-11, harmonic_tol=1e-10, n_max=256)
        assert sol.converged
        errs[pin] = abs(fit_harmonic(sol.tau, sol.theta, amp).gain / h_ref.gain - 1)
        norms[pin] = np.max(np.abs(sol.states[0] ** 2 + sol.states[1] ** 2 - 1))
    assert type(prob.pin).__name__ == "LeafPin"
    assert norms["drift"] < 0.1 * np.ptp(Y[1]) ** 4
    assert errs["linear"] > 1e-5                   # the effect being corrected is real
    assert errs["drift"] < 0.1 * errs["linear"]
    assert errs["auto"] < 1e-8 and norms["auto"] < 1e-9


def test_pin_from_marched_cycles_removes_the_higher_order_drift():
    """At 15 m/s^2 (|phi| ~ 0.25 rad) the second-order pinning leaves ~1e-4 in the gain
    (order phi^4 and up, all through the transient). Taking the conserved quantity from
    the state 8 periods into the march leaves only the transient remaining then, which
    has decayed by exp(-zeta w0 8 T) ~ 8e-5 at 0.8 Hz: the error must drop by more than
    1e3 (the reference: DOP853 over 26 periods, transient below 1e-13)."""
    eq, p = _pendulum()
    amp, freq = 15.0, 0.8
    x_eq = np.array([1.0, 0.0, 0.0])
    tau, Y = _march(_pendulum_rhs, x_eq, freq, amp, cycles=int(8 * freq) + 20)
    h_ref = fit_harmonic(tau, Y[1], amp)
    prob = PeriodicProblem(eq, x_eq, p, amp, axis=0, output_index=1, pin="drift")
    err = {}
    for k in (0, 8):
        sol = prob.solve(freq, tol=1e-11, harmonic_tol=1e-10, n_max=256, pin_cycles=k,
                         pin_rtol=1e-10)
        assert sol.converged
        err[k] = abs(fit_harmonic(sol.tau, sol.theta, amp).gain / h_ref.gain - 1)
    assert err[0] > 1e-5                         # the effect being corrected is real
    assert err[8] < 1e-3 * err[0]


def test_reduction_keeps_the_output_state():
    """Two springs on one mass (q1' = q2' = v): the reduction eliminates q2 = q1 - c. Asked
    for q2, the solver keeps the full equations; asked for q1, it reduces. The two springs
    move together, so both answers are the same linear response (1/(k1 + k2 - m w^2 + jcw)),
    known in closed form."""
    k1, k2, c = 30.0, 10.0, 0.8
    eq, p = _toy(lambda x, a, p: ca.vertcat(x[2], x[2], -k1 * x[0] - k2 * x[1] - c * x[2] + a), 3)
    f, w = 0.7, 2 * np.pi * 0.7
    expect = abs(1.0 / (k1 + k2 - w ** 2 + 1j * c * w))
    for out, reduced in ((0, True), (1, False)):
        prob = PeriodicProblem(eq, np.zeros(3), p, 1.0, axis=0, output_index=out)
        assert (prob.reduction is not None) == reduced
        sol = prob.solve(f)
        assert fit_harmonic(sol.tau, sol.theta, 1.0).gain == pytest.approx(expect, rel=1e-9)


# --------------------------------------------------------------------------- Floquet
def test_floquet_of_linear_oscillator_is_exp_lambda_T():
    w0, zeta, f = 2 * np.pi * 1.3, 0.15, 0.7
    eq, p = _toy(lambda x, a, p: ca.vertcat(x[1], -w0 ** 2 * x[0] - 2 * zeta * w0 * x[1] + a), 2)
    prob = PeriodicProblem(eq, np.zeros(2), p, 1.0, axis=0, output_index=0)
    sol = prob.solve(f)
    lam = np.linalg.eigvals(np.array([[0, 1], [-w0 ** 2, -2 * zeta * w0]]))
    expect = np.sort_complex(np.exp(lam / f))
    assert np.allclose(np.sort_complex(sol.floquet), expect, rtol=1e-10, atol=1e-14)
    assert sol.stable


def test_negative_damping_is_flagged():
    """An undamped-and-then-some oscillator (zeta < 0) still has a periodic solution of the
    HB equations, but it is unstable: the flag says so."""
    w0, zeta = 2 * np.pi, -0.05
    eq, p = _toy(lambda x, a, p: ca.vertcat(x[1], -w0 ** 2 * x[0] - 2 * zeta * w0 * x[1] + a), 2)
    sol = PeriodicProblem(eq, np.zeros(2), p, 1.0, axis=0, output_index=0).solve(1.7)
    assert sol.converged and not sol.stable and sol.flag == "unstable"


# ----------------------------------------------------------------------- linear BDFT
def test_frequency_response_second_order_closed_form():
    w0, zeta = 2 * np.pi * 2.0, 0.2
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * zeta * w0]])
    f = np.geomspace(0.1, 50, 1000)
    w = 2 * np.pi * f
    G = transfer(A, np.array([0.0, 1.0]), np.array([1.0, 0.0]), f)
    expect = 1.0 / (w0 ** 2 - w ** 2 + 2j * zeta * w0 * w)
    assert np.allclose(G, expect, rtol=1e-12, atol=0)


def test_modal_split_with_defective_zero_cluster():
    """x1' = x2 (a position integrating a conserved rate) next to a damped oscillator:
    the zero eigenvalue is defective (index 2); the resolvent must still be exact."""
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[2:, 2:] = [[0.0, 1.0], [-30.0, -1.0]]
    A[0, 3] = 0.7    # couples the oscillator into the integrator
    sp = modal_split(A)
    assert sp.eigvals.size == 2 and sp.left_null.shape[1] == 2
    r = np.array([0.3, -1.0, 2.0, 0.5])
    for s in (0.5j, 3.0j, -7j + 0.1):
        assert np.allclose(sp.resolvent_apply(s, r), np.linalg.solve(s * np.eye(4) - A, r),
                           rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def pilot():
    from pilotbdft.analysis.steady.sweep import Setting, SweepOptions, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model()
    runner = SweepRunner(pm)
    eq = pm.equations()
    setting = Setting(kp=0.5, kv=0.0, alpha=1.0, amplitude=1.0)
    pv = runner.param_vector(setting, np.full(16, 0.05))
    x_eq, _ = settle(eq, pv, eq.state_vector(pm.initial_state(0.0)), tol=1e-10, max_rounds=8)
    return SimpleNamespace(pm=pm, runner=runner, eq=eq, pv=pv, x_eq=x_eq, setting=setting)


def _counts(pm) -> SimpleNamespace:
    """The pilot's state counts, derived from its parts (the assembled model's handles
    pm.bodies, pm.joint_springs, pm.muscles, pm.soft_pivot), not from its equations nor
    from the reduction and the leaf that the tests check (issue 33).

    Parts: F free bodies (humerus, forearm: `RigidBody`), H bodies hinged to the airframe
    about a fixed axis (the stick: `HingedBody`), J spherical joints with a rotational
    spring (shoulder, elbow, wrist), the soft pivot (a 3-D deflection) and M muscles.

    * nx: a free body has its angular momentum (3), attitude quaternion (4) and centre-of-
      mass position (3); a hinged body its momentum about the axis (1), hinge angle (1) and
      position (3); a joint spring its relative rotation as a quaternion (4); the pivot its
      deflection (3); a muscle its path vector (3) and work integrator (1):
      nx = 10 F + 5 H + 4 J + 3 + 4 M.
    * feedback: every state but those no rate reads, the body positions and the work
      integrators: nx - 3 (F + H) - M.
    * linear invariants: the "position-like" states -- body positions, the pivot
      deflection and the muscle path vectors, 3 (F + H + 1 + M) -- have rates that are
      differences of velocities of body-fixed points. The velocity of a point r of a free
      body is v_parent + dR/dt (r - r_joint): affine in r, with the nine entries of dR/dt
      as new functions of the state; of a body hinged about a fixed axis a, dR/dt =
      th' (-sin th (I - a a^T) + cos th [a x]): two new functions. So the rates span at
      most 9 F + 2 H functions, and exactly that many when the attachment points are in
      general position (each free body carries three points not coplanar with its
      proximal joint, the stick a point off its axis); every further position-like state
      is a constant combination of others: 3 (F + H + 1 + M) - (9 F + 2 H) invariants.
      Among the fed-back ones (pivot and muscles, the body positions excluded):
      3 (1 + M) - (9 F + 2 H).
    * reduced unknowns: feedback minus the fed-back linear invariants.
    * leaf (nonlinear invariants of kinematic form): the 9 F + 2 H position-like states
      left are functions of the attitudes, and the rotational states exceed the 3 F + H
      rotational degrees of freedom by 4 F + H + 4 J - (3 F + H) = F + 4 J (quaternion
      norms, joint rotations tied to the body attitudes): 10 F + 2 H + 4 J.
    * a second count of the reduced unknowns: the leaf plus a coordinate and a momentum
      per degree of freedom, 2 (3 F + H) + leaf (the muscles have no state of their own
      that feeds back: activation is eq. 57's algebraic clip).
    """
    from pilotbdft.mechanics.bodies import HingedBody, RigidBody
    F = sum(isinstance(b, RigidBody) for b in pm.bodies.values())
    H = sum(isinstance(b, HingedBody) for b in pm.bodies.values())
    J, M = len(pm.joint_springs), len(pm.muscles)
    assert pm.soft_pivot   # the counts below include its deflection
    nx = 10 * F + 5 * H + 4 * J + 3 + 4 * M
    feedback = nx - 3 * (F + H) - M
    span = 9 * F + 2 * H
    linear = 3 * (F + H + 1 + M) - span
    reduced = feedback - (3 * (1 + M) - span)
    leaf = 10 * F + 2 * H + 4 * J
    return SimpleNamespace(F=F, H=H, J=J, M=M, nx=nx, feedback=feedback, linear=linear,
                           reduced=reduced, leaf=leaf, dof=3 * F + H)


def test_state_counts_follow_from_the_parts(pilot):
    """The pilot's equations, its linear-invariant reduction and its invariant leaf have
    the sizes `_counts` derives from its bodies, joints, pivot and muscles (104 states, 79
    fed back, 40 linear invariants, 48 reduced unknowns, 34 leaf invariants for 2 free
    bodies, the hinged stick, 3 joints and 16 muscles), and the two counts of the reduced
    unknowns agree with each other."""
    c = _counts(pilot.pm)
    assert (c.F, c.H, c.J, c.M) == (2, 1, 3, 16)   # the parts named in pilot/assembly.py
    assert c.reduced == 2 * c.dof + c.leaf          # the two derivations agree
    eq = pilot.eq
    assert eq.nx == c.nx
    prob = PeriodicProblem(eq, pilot.x_eq, pilot.pv, 1.0,
                           output_index=eq.state_slices["stick.spring"].start)
    assert prob.reduction.invariants.count == c.linear
    assert prob.n == c.reduced
    assert prob.pin.leaf.count == prob.W.shape[1] == c.leaf


def test_state_counts_follow_the_parts_of_another_model():
    """The same derivation predicts the 19-muscle pilot (the three deltoid bundles added:
    116 states, 49 linear invariants; the reduced unknowns and the leaf do not change,
    as a muscle adds a path vector but no degree of freedom), so the formulas are not
    fitted to the 16-muscle model. Found at the initial pose (the reduction and the leaf
    are properties of the equations, not of the equilibrium)."""
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot, with_overrides
    params = with_overrides(load_pilot(), {"muscles": {k: {"enabled": True}
                                                    for k in ("DELT1", "DELT2", "DELT3")}})
    pm = build_pilot_model(params)
    c = _counts(pm)
    assert c.M == 19 and c.reduced == 2 * c.dof + c.leaf
    eq = pm.equations()
    pv = SweepRunner(pm).param_vector(Setting(0.5, 0.0, 1.0, 1.0), np.full(c.M, 0.05))
    prob = PeriodicProblem(eq, eq.state_vector(pm.initial_state(0.0)), pv, 1.0,
                           output_index=eq.state_slices["stick.spring"].start)
    assert (eq.nx, prob.reduction.invariants.count, prob.n, prob.pin.leaf.count) == \
        (c.nx, c.linear, c.reduced, c.leaf)


def test_linear_bdft_equals_direct_solve_and_small_amplitude_nonlinear(pilot):
    """linear_bdft (modal split of the 79 feedback states) against a dense complex solve
    of the full 104-state linearisation (both counts derived in `_counts`), and against
    harmonic balance of the nonlinear model at 1e-3 m/s^2 (nonlinear terms ~1e-3 relative
    smaller than at 1 m/s^2, where the sweep differs from the linearisation by ~1e-3:
    expect ~1e-6)."""
    from pilotbdft.analysis.linear.modal import linearize
    eq, f = pilot.eq, np.geomspace(0.8, 8, 7)
    gain, phase = linear_bdft(eq, pilot.x_eq, pilot.pv, f)
    A, B = linearize(eq, pilot.x_eq, pilot.pv)
    i = eq.state_slices["stick.spring"].start
    b = B[:, eq.input_slices["airframe_accel"].start + 2]
    G = np.array([np.linalg.solve(2j * np.pi * fi * np.eye(eq.nx) - A, b)[i] for fi in f])
    assert np.allclose(gain, np.abs(G), rtol=1e-9)
    assert np.allclose(phase, np.degrees(np.angle(G)), atol=1e-7)
    prob = PeriodicProblem(eq, pilot.x_eq, pilot.pv, 1e-3, output_index=i)
    sols = periodic_sweep(prob, f, floquet_points=0)
    hs = [fit_harmonic(s.tau, s.theta, 1e-3) for s in sols.values()]
    assert np.allclose([h.gain for h in hs], gain, rtol=1e-5)
    assert np.allclose([h.phase_deg for h in hs], phase, atol=1e-3)


@pytest.mark.slow
def test_pilot_harmonic_balance_matches_time_marching(pilot):
    """At 1 m/s^2 (kp = 0.5, a0 = 0.05) the harmonic-balance gains and phases agree with
    the time-marching sweep (CVODES rtol 1e-9 on the scaled response, steady to 1e-7)
    within the issue's goals, 1e-4 relative and 0.01 deg (observed ~1e-6)."""
    from pilotbdft.analysis.steady.marching import SteadyStateProblem, steady_states
    from pilotbdft.analysis.compiled import cycle_integrator
    from pilotbdft.analysis.steady.sweep import SweepOptions
    eq, f, amp = pilot.eq, [1.2, 4.0], 1.0
    ci = cycle_integrator(eq, rtol=1e-9, atol=1e-11)
    i = eq.state_slices["stick.spring"].start
    ref = steady_states(SteadyStateProblem(ci, pilot.x_eq, pilot.pv, amp, i), f,
                        SweepOptions(tol=1e-7))
    prob = PeriodicProblem(eq, pilot.x_eq, pilot.pv, amp, output_index=i)
    sols = periodic_sweep(prob, f)
    for fi in f:
        h_ref = fit_harmonic(ref[fi].tau, ref[fi].theta, amp)
        h = fit_harmonic(sols[fi].tau, sols[fi].theta, amp)
        assert sols[fi].converged and sols[fi].stable
        assert h.gain == pytest.approx(h_ref.gain, rel=1e-4)
        assert h.phase_deg == pytest.approx(h_ref.phase_deg, abs=0.01)


def test_coupled_step_changes_the_path_not_the_orbit(pilot):
    """At 5 m/s^2 near the resonance (2 Hz) the coupled step (the orbit's Jacobian on the
    dynamic modes, `periodic_coupling`) must reach the orbit the equilibrium-Jacobian
    step reaches, both solved to a residual of 1e-10 (the gains then agree to ~1e-12),
    in at most a third of the iterations (measured 17 against 110)."""
    i = pilot.eq.state_slices["stick.spring"].start
    sols = {}
    for coupled in (False, True):
        prob = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 5.0, output_index=i,
                               coupled=coupled)
        sols[coupled] = prob.solve(2.0, tol=1e-10, floquet_points=0, max_iter=200)
        assert sols[coupled].converged
    assert sols[True].iterations <= sols[False].iterations / 3
    h = {k: fit_harmonic(v.tau, v.theta, 5.0) for k, v in sols.items()}
    assert h[True].gain == pytest.approx(h[False].gain, rel=1e-9)
    assert h[True].phase_deg == pytest.approx(h[False].phase_deg, abs=1e-7)


# ------------------------------------------------------------------ sweep integration
def test_reduced_and_full_equations_give_the_same_orbit(pilot):
    """Eliminating the 40 linear invariants (bondgraph.reduction) changes the unknowns, not
    the orbit: the linear invariants were pinned exactly on the full equations too, so the
    gains agree to the solver tolerance (1e-9), and x_final is the full state (the states
    that feed back agree; body positions, left at the equilibrium by the full solve, are
    recovered from the invariants by the reduced one)."""
    from pilotbdft.analysis.steady.marching import fit_harmonic
    i = pilot.eq.state_slices["stick.spring"].start
    sols = {}
    for reduce in (True, False):
        prob = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 1.0, output_index=i, reduce=reduce)
        fed = prob.idx
        sols[reduce] = prob.solve(2.0, floquet_points=0)
        # the unknowns: the feedback states (all but the body positions and the muscles'
        # work integrators), and what the linear-invariant reduction leaves of them
        # (derived from the model's parts in `_counts`)
        counts = _counts(pilot.pm)
        assert prob.n == (counts.reduced if reduce else counts.feedback)
    h = {k: fit_harmonic(v.tau, v.theta, 1.0) for k, v in sols.items()}
    assert h[True].gain == pytest.approx(h[False].gain, rel=1e-8)
    assert h[True].phase_deg == pytest.approx(h[False].phase_deg, abs=1e-6)
    assert sols[True].x_final.size == pilot.eq.nx
    np.testing.assert_allclose(sols[True].x_final[fed], sols[False].x_final[fed], atol=1e-8)


def test_sweep_solver_option(pilot):
    """SweepRunner(solver="periodic") hands the same results as the periodic solver called
    directly (fit of its output grid); an unknown solver is refused."""
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    with pytest.raises(ValueError, match="solver"):
        SweepRunner(pilot.pm, SweepOptions(solver="euler"))
    runner = SweepRunner(pilot.pm, SweepOptions(solver="periodic"))
    assert runner.options["solver"] == "periodic"
    f = [2.0, 5.0]
    ds = runner.run(pilot.setting, f, np.full(16, 0.05), start=(pilot.x_eq, 0.0))
    i = pilot.eq.state_slices["stick.spring"].start
    sols = periodic_sweep(PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 1.0, output_index=i), f,
                          pin_decay=PIN_DECAY)   # the sweep's default
    g = [fit_harmonic(sols[x].tau, sols[x].theta, 1.0).gain for x in f]
    assert np.allclose(ds["gain"].values, g, rtol=1e-9)
    assert ds["converged"].values.all()
    assert ds["spectrum"].shape[1] == 64 * 4 // 2 + 1     # the marching grid's spectrum


@pytest.mark.slow
def test_default_solver_follows_the_accuracy_goal(pilot):
    """The rule of issue 11: the sweep defaults to the periodic solver only if it meets the
    accuracy goal against tightly converged time marching (CVODES rtol 1e-9, steady to
    1e-7) on the default model: gains within 1e-4 relative and phases within 0.01 deg at
    1 and 5 m/s^2. Measured here at three frequencies (low, resonance, high); the default
    must be what the measurement says."""
    import inspect

    from pilotbdft.analysis.steady.sweep import Setting, SweepOptions, SweepRunner
    f, a0 = [0.8, 2.3, 8.0], np.full(16, 0.05)
    ok = True
    for amp in (1.0, 5.0):
        s = Setting(kp=0.5, kv=0.0, alpha=1.0, amplitude=amp)
        hb = SweepRunner(pilot.pm, SweepOptions(solver="periodic")).run(s, f, a0)
        ref = SweepRunner(pilot.pm, SweepOptions(solver="marching", rtol=1e-9, atol=1e-11, tol=1e-7,
                          max_cycles=800)).run(s, f, a0)
        ok &= bool(np.all(np.abs(hb["gain"].values / ref["gain"].values - 1) <= 1e-4))
        ok &= bool(np.all(np.abs(hb["phase"].values - ref["phase"].values) <= 0.01))
    default = inspect.signature(SweepOptions).parameters["solver"].default
    assert default == ("periodic" if ok else "marching")


def test_cli_bdft_linear_preview(tmp_path, pilot):
    """`bdft --linear` writes the linearised BDFT of the setting; its numbers are those of
    linear_bdft at the sweep's equilibrium (same routine, default tolerance)."""
    import csv
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "pilotbdft", "bdft", "--linear", "--a0", "0.05",
                        "--kp", "0.5", "--alpha", "1", "--no-bare", "--freqs", "1,3",
                        "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "linear_bdft.csv").open()))
    assert [row["setting"] for row in rows] == ["kp=0.5, alpha=1"] * 2
    x_eq, _ = settle(pilot.eq, pilot.pv, pilot.eq.state_vector(pilot.pm.initial_state(0.0)))
    gain, phase = linear_bdft(pilot.eq, x_eq, pilot.pv, [1.0, 3.0])
    assert np.allclose([float(row["gain_rad_per_mps2"]) for row in rows], gain, rtol=1e-7)
    assert np.allclose([float(row["phase_deg"]) for row in rows], phase, atol=1e-5)


def test_pilot_leaf_coordinates_do_not_follow_round_off(pilot):
    """Which states the pilot's leaf eliminates is a property of the model, not of
    round-off: the equilibrium moved by 1e-13 (relative) keeps the same choice (LAPACK's
    pivoted QR broke the model's exact ties by round-off, and one such choice integrated
    the leaf 300 times less accurately), and a quaternion's w is eliminated, not its
    vector part."""
    from pilotbdft.bondgraph.invariant_leaf import invariant_leaf
    from pilotbdft.analysis.steady.periodic import reduction_for
    red = reduction_for(pilot.eq, pilot.pv, pilot.x_eq)
    pr, xr = red.parameters(pilot.pv, pilot.x_eq), red.reduce_state(pilot.x_eq)
    base = invariant_leaf(red, pr, xr)
    rng = np.random.default_rng(3)
    for _ in range(3):
        moved = invariant_leaf(red, pr, xr * (1 + 1e-13 * rng.standard_normal(xr.size)))
        assert np.array_equal(moved.eliminated, base.eliminated)
    q = red.kept[base.states]   # full-model indices of the leaf's states
    for name in ("shoulder.spring", "elbow.spring", "wrist.spring"):
        w = pilot.eq.state_slices[name].start
        if w in q:
            assert w in red.kept[base.eliminated], name


def test_second_problem_of_a_model_reuses_its_reduction_and_leaf(pilot, monkeypatch):
    """The reduction and the leaf are found once per model (~0.25 s on the pilot): a second
    problem of the same setting at another amplitude finds neither again (a regression
    recomputed both for every problem, tripling the 5 m/s^2 sweep's time)."""
    import pilotbdft.analysis.steady.pin as periodic_pin
    import pilotbdft.bondgraph.reduction as reduction
    out = pilot.eq.state_slices["stick.spring"].start
    first = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 1.0, output_index=out)

    def refuse(*args, **kwargs):
        raise AssertionError("found again")
    monkeypatch.setattr(reduction, "reduce_states", refuse)
    monkeypatch.setattr(periodic_pin, "invariant_leaf", refuse)
    second = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 5.0, output_index=out)
    assert second.reduction is first.reduction
    assert np.array_equal(second.pin.leaf.eliminated, first.pin.leaf.eliminated)


def test_pilot_leaf_holds_along_a_forced_march(pilot):
    """The pilot's 34 nonlinear invariants (joint quaternions, muscle path vectors, the
    soft pivot) of kinematic form: along a tight CVODES march (rtol 1e-11) at 5 m/s^2, 2 Hz,
    the leaf's gap stays at the integration error while the first-order pin W^T (x - x_eq)
    drifts by the second-order amount the exact pin removes."""
    prob = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 5.0, output_index=pilot.eq.state_slices[
        "stick.spring"].start)
    assert type(prob.pin).__name__ == "LeafPin"
    assert prob.pin.leaf.count == prob.W.shape[1] == _counts(pilot.pm).leaf   # 34, see _counts
    eq = prob.eq
    x, t = ca.SX.sym("x", eq.nx), ca.SX.sym("t")
    u = ca.DM(prob.u_dir) * 5.0 * ca.sin(2 * ca.pi * 2.0 * t)
    ode = eq.function()(t, x, u, ca.DM(prob.pvec))
    march = ca.integrator("m", "cvodes", {"x": x, "t": t, "ode": ode}, 0.0, [0.5, 1.0, 1.5],
                          {"reltol": 1e-11, "abstol": 1e-13, "max_num_steps": 10 ** 6})
    X = np.array(march(x0=prob.x_eq)["xf"])
    gaps = [np.max(np.abs(prob.pin.leaf.gap(X[:, j], prob.pvec))) for j in range(X.shape[1])]
    drift = [np.max(np.abs(prob.W.T @ (X[prob.idx, j] - prob.x_eq[prob.idx])))
             for j in range(X.shape[1])]
    assert max(gaps) < 1e-7 and min(drift) > 1e-4


def test_follow_first_harmonic_moves_the_lowest_order_products():
    """A correction made of the lowest-order products of a first harmonic a (|a|^2 in the
    mean, |a|^2 a, a^2, a^3) follows a -> z a exactly: the continuation's start."""
    from pilotbdft.analysis.steady.samples import follow_first_harmonic
    rng = np.random.default_rng(5)
    c = rng.standard_normal((4, 3)) + 1j * rng.standard_normal((4, 3))   # per harmonic, 3 states
    N = 16
    t = np.arange(N) / N

    def correction(a):
        terms = [c[0].real * abs(a) ** 2, c[1] * abs(a) ** 2 * a, c[2] * a ** 2, c[3] * a ** 3]
        out = terms[0][:, None] * np.ones(N)
        for k in (1, 2, 3):
            out = out + 2 * np.real(terms[k][:, None] * np.exp(2j * np.pi * k * t)[None, :])
        return out
    a, z = 0.7 - 0.4j, 1.3 * np.exp(0.6j)
    np.testing.assert_allclose(follow_first_harmonic(correction(a), z), correction(z * a),
                               rtol=1e-12, atol=1e-12)


def test_harmonics_needed_is_the_smallest_count_the_tail_test_passes():
    """harmonics_needed against brute force: the smallest H whose top TAIL harmonics are
    below tol, for geometric decays seen through the first 7 harmonics (the count beyond
    them extrapolated from the last two, exact for a geometric decay)."""
    from pilotbdft.analysis.steady.samples import TAIL, harmonics_needed
    tol = 1e-4

    def passes(rel, H):
        return np.max(rel[max(1, H - TAIL):H]) <= tol
    for rho in (0.05, 0.1, 0.2, 0.3, 0.5):
        rel = rho ** np.arange(60)                        # harmonics 1..60, rel[0] = 1
        smallest = next(H for H in range(TAIL + 1, 60) if passes(rel, H))
        assert harmonics_needed(rel[:7], tol) == smallest, rho
        assert passes(rel, harmonics_needed(rel[:7], tol))


def test_a_settings_orbit_does_not_depend_on_the_setting_solved_before():
    """Two settings of one model: the second's orbit, bit for bit, whether or not the
    first was solved before it on the same Equations object (what it finds once per model
    and keeps, the reduction and the leaf, must not carry the first setting's point: a
    leaf found there made a killed and resumed population run differ from the
    uninterrupted one)."""
    from pilotbdft.analysis.steady.sweep import Setting, SweepOptions, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model

    def orbit(first_too):
        pm = build_pilot_model()
        runner, eq = SweepRunner(pm), pm.equations()
        out = eq.state_slices["stick.spring"].start
        settings = [Setting(kp, 0.0, alpha, 5.0) for kp, alpha in ((0.5, 1.0), (1.25, 5.0))]
        for s in settings[0 if first_too else 1:]:   # at a0 = 0.1 their leaves' coordinates differ
            pv = runner.param_vector(s, np.full(16, 0.1))
            x_eq, _ = runner.equilibrium(s, np.full(16, 0.1))
            sol = PeriodicProblem(eq, x_eq, pv, 5.0, output_index=out).solve(2.0)
        return sol.states
    np.testing.assert_array_equal(orbit(first_too=True), orbit(first_too=False))


def test_leaf_is_found_at_an_equilibrium_solved_to_the_sweeps_tolerance(pilot):
    """An equilibrium settled to the sweep's tolerance (not the fixture's 1e-10) leaves round-off of ~1e-8 in the left null space on states no
    invariant involves. The leaf must still be found: an absolute support threshold of
    1e-8 took those states in, no leaf fitted, and the problem fell back to the drift pin
    without saying so (2e-3 in gain at 5 m/s^2 without a march). The orbit then agrees
    with the tight equilibrium's within the accuracy goal (1e-4 in gain, 0.01 deg), and
    the solution says its conserved quantities were held exactly."""
    out = pilot.eq.state_slices["stick.spring"].start
    # settled by free response to the sweep's default tolerance (the runner itself now
    # returns the operating point's tight Newton solution when it has one)
    x_loose, _ = settle(pilot.eq, pilot.pv, pilot.eq.state_vector(pilot.pm.initial_state(0.0)))
    f = np.array(pilot.eq.function()(0.0, x_loose, np.zeros(pilot.eq.u.numel()), pilot.pv))
    assert np.max(np.abs(f)) > 1e-8        # the case in question: a loose equilibrium
    h = {}
    for name, x in (("loose", x_loose), ("tight", pilot.x_eq)):
        prob = PeriodicProblem(pilot.eq, x, pilot.pv, 5.0, output_index=out)
        assert prob.pin.kind == "leaf", name
        sol = prob.solve(2.0)
        assert sol.converged and sol.pin_exact
        h[name] = fit_harmonic(sol.tau, sol.theta, 5.0)
    assert h["loose"].gain == pytest.approx(h["tight"].gain, rel=1e-4)
    assert h["loose"].phase_deg == pytest.approx(h["tight"].phase_deg, abs=0.01)


def test_the_pin_in_use_is_reported(pilot):
    """A solution says whether its conserved quantities were held exactly: not with the
    drift pin (second order) on the pilot, exactly with the leaf, and exactly when there
    is nothing to hold (a damped oscillator without conserved quantities)."""
    from pilotbdft.analysis.steady.sweep import _periodic_diagnostics
    out = pilot.eq.state_slices["stick.spring"].start
    drift = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 1.0, output_index=out, pin="drift")
    leaf = PeriodicProblem(pilot.eq, pilot.x_eq, pilot.pv, 1.0, output_index=out)
    assert (drift.pin.kind, leaf.pin.kind) == ("drift", "leaf")
    assert _periodic_diagnostics(drift.solve(3.0))["hb_pin_exact"] == 0.0
    assert _periodic_diagnostics(leaf.solve(3.0))["hb_pin_exact"] == 1.0
    eq, p = _toy(lambda x, a, p: ca.vertcat(x[1], -40 * x[0] - 2 * x[1] + a), 2)
    osc = PeriodicProblem(eq, np.zeros(2), p, 1.0, axis=0, output_index=0)
    assert osc.pin.kind == "none" and osc.solve(1.0).pin_exact


# ------------------------------------------------------------ a kink: aliasing
# An oscillator with a one-sided spring (a contact, or a muscle that only pulls): its
# force has a kink, so its harmonics decay only algebraically and those above N/2 alias
# into the solved ones unless the rates are sampled more densely (as the pilot's at the
# main job's activations, which reach their clip within a cycle).
K2, GAP = 3 * (2 * np.pi) ** 2, 0.02


def _one_sided():
    return _toy(lambda x, a, p: ca.vertcat(
        x[1], -K * x[0] - C * x[1] - K2 * ca.fmax(x[0] - GAP, 0) + a), 2)


def _one_sided_rhs(t, y, a):
    return [y[1], -K * y[0] - C * y[1] - K2 * max(y[0] - GAP, 0.0) + a]


def test_upsample_is_trigonometric_interpolation():
    from pilotbdft.analysis.steady.samples import resample, upsample
    X = np.random.default_rng(3).standard_normal((3, 16))
    np.testing.assert_allclose(upsample(X, 4), resample(X, 64), atol=1e-13)
    np.testing.assert_allclose(upsample(X, 4)[:, ::4], resample(resample(X, 64), 16), atol=1e-13)


@pytest.mark.parametrize("freq", [0.45, 0.7])
def test_a_kinked_rate_is_sampled_densely_enough(freq):
    """At A = 2 m/s^2 the swing crosses the gap (x up to 0.04-0.06 against 0.02): against a
    DOP853 march (rtol 1e-12), the default solve must be within the aliasing budget,
    2 ALIAS_TOL in gain and in phase (rad; the estimate of one doubling is about the error
    left for a kink), having sampled the rates more densely; the same solve sampled at the
    N instants alone (alias_tol = inf) must miss it by more than 5x, or this model would
    not test the aliasing at all."""
    from pilotbdft.analysis.steady.tolerances import ALIAS_TOL
    eq, p = _one_sided()
    amp = 2.0
    prob = PeriodicProblem(eq, np.zeros(2), p, amp, axis=0, output_index=0)
    tau, Y = _march(_one_sided_rhs, [0.0, 0.0], freq, amp, cycles=int(60 * freq) + 30, n=256)
    assert Y[0].max() > 1.5 * GAP
    ref = fit_harmonic(tau, Y[0], amp)

    def errors(sol):
        h = fit_harmonic(sol.tau, sol.theta, amp)
        return abs(h.gain / ref.gain - 1), np.radians(abs(h.phase_deg - ref.phase_deg))
    sol = prob.solve(freq)
    assert sol.converged and sol.oversample > 1
    assert max(errors(sol)) <= 2 * ALIAS_TOL
    aliased = prob.solve(freq, alias_tol=np.inf)
    assert aliased.converged and aliased.oversample == 1
    assert max(errors(aliased)) > 5 * 2 * ALIAS_TOL


def test_a_resumed_sweep_keeps_the_oversampling_it_reached():
    """A sweep resumed from a solution's carry (as the store keeps it with a finished
    unit) repeats the uninterrupted one bit for bit, also where the rates were sampled
    more densely: the carry holds the oversampling the next frequency starts from."""
    eq, p = _one_sided()
    freqs = [0.4, 0.5, 0.6, 0.7]

    def sweep(fs, carry=None):
        prob = PeriodicProblem(eq, np.zeros(2), p, 2.0, axis=0, output_index=0)
        return periodic_sweep(prob, fs, carry=carry)
    full = sweep(freqs)
    assert full[0.5].oversample > 1 and full[0.5].carry[2] == full[0.5].oversample
    resumed = sweep(freqs[2:], carry=full[0.5].carry)
    for f in freqs[2:]:
        np.testing.assert_array_equal(resumed[f].states, full[f].states)
        assert resumed[f].oversample == full[f].oversample


def test_a_nan_first_residual_is_reported_not_converged(monkeypatch):
    """Rates that are NaN from the first iterate on (a model that cannot be evaluated
    there): the solve ends flagged not converged, with the linearised solution, so the
    sweep can march the frequency instead (it raised UnboundLocalError)."""
    eq, p = _duffing()
    prob = PeriodicProblem(eq, np.zeros(2), p, 0.2, axis=0, output_index=0)
    monkeypatch.setattr(prob, "rates", lambda X, t, w: np.full_like(X, np.nan))
    sol = prob.solve(1.0)
    assert not sol.converged and sol.flag == "not converged" and not np.isfinite(sol.change)
    assert np.all(np.isfinite(sol.theta))
