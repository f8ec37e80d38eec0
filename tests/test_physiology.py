"""Hill-type muscle (chapter section 3.4, eqs. 37-55) and reflex law (3.5, eqs. 56-57).

Every check compares the library with something computed independently here: the
curve formulas typed again from the chapter, a sympy proof of Maxwell reciprocity for radial laws
(eq. 54), Newton-Euler by hand for one muscle on one body, trapezoid integrals of
powers rebuilt from the state trajectory, energy bookkeeping, and the muscle length
rebuilt from the bodies' poses.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import cumulative_trapezoid, quad, trapezoid

from pilotbdft.bondgraph import Model, generate, simulate
from pilotbdft.mechanics import Ground, RigidBody
from pilotbdft.mechanics.rotations import np_quat_to_matrix, np_rotvec_matrix
from pilotbdft.physiology import VMAX, clip, f1, f2, f3, hill_muscle, reflex_activation
from pilotbdft.physiology.muscle import MuscleOptions, MuscleSpec, ReflexLaw
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot


# ----------------------------------------------------------------------------- eq. (40)
# The chapter's curves, typed again from eq. (40) (not imported from the library).
def f1_ref(x):
    return math.exp(-40 * (x - 0.95) ** 4 + (x - 0.95) ** 2)


def f2_ref(v):
    return 1.6 * (1 - math.exp(-1.1 / (1 - v) ** 4 + 0.1 / (1 - v) ** 2))


def f3_ref(x):
    return 1.3 * math.atan(0.1 * (x - 0.22) ** 10)


def _both(fn, x):
    """The library function on a NumPy number and on a CasADi DM."""
    return float(fn(np.float64(x))), float(fn(ca.DM(x)))


@pytest.mark.parametrize("fn, ref, x", [
    (f1, f1_ref, 0.5), (f1, f1_ref, 1.05), (f1, f1_ref, 1.4),
    (f2, f2_ref, -1.0), (f2, f2_ref, -0.3), (f2, f2_ref, 0.4),
    (f3, f3_ref, 0.9), (f3, f3_ref, 1.3), (f3, f3_ref, 1.6),
])
def test_hill_curves_match_eq40(fn, ref, x):
    for val in _both(fn, x):
        assert val == pytest.approx(ref(x), rel=1e-13, abs=1e-15)


def test_hill_curve_special_values():
    # f1 peaks at x = 0.95 with value e^0 = 1
    assert _both(f1, 0.95) == (1.0, 1.0)
    # isometric force-velocity factor: 1.6 (1 - e^(-1.1 + 0.1)) = 1.6 (1 - 1/e)
    for val in _both(f2, 0.0):
        assert val == pytest.approx(1.6 * (1 - math.exp(-1.0)), rel=1e-15)
    # (1.22 - 0.22)^10 = 1, so f3 = 1.3 atan(0.1); f3 vanishes at x = 0.22
    for val in _both(f3, 1.22):
        assert val == pytest.approx(1.3 * math.atan(0.1), rel=1e-15)
    assert _both(f3, 0.22) == (0.0, 0.0)


def test_f2_guard_and_monotonicity():
    # at v = 0.9 the exponent is -1.1e4 + 10: f2 equals its limit 1.6 in floating point,
    # and the clamp keeps it there (finite) through and beyond the pole at v = 1
    for v in (0.9, 0.95, 1.0, 2.0, 10.0):
        for val in _both(f2, v):
            assert np.isfinite(val) and val == 1.6
    vs = np.array([0.9, 1.0, 2.0, 10.0])
    assert np.array_equal(f2(vs), np.full(4, 1.6))
    # the CasADi derivative exists (no 0 * inf) at and beyond the pole
    v = ca.SX.sym("v")
    d = ca.Function("d", [v], [ca.jacobian(f2(v), v)])
    for vv in (0.5, 0.9, 1.0, 3.0):
        assert np.isfinite(float(d(vv)))
    # monotone increasing on [-1, 0.9]: d f2/dv = -1.6 e^g dg/dv with
    # g = -1.1/w^4 + 0.1/w^2, w = 1 - v, dg/dw = (4.4 - 0.2 w^2)/w^5 > 0 for w < sqrt(22)
    grid = np.linspace(-1.0, 0.9, 4001)
    vals = f2(grid)
    assert np.all(np.diff(vals) >= 0)
    # (above v ~ 0.55, e^g < 1e-16 and f2 is 1.6 to the last bit; below it the rise is
    # resolvable in float64)
    strict = grid <= 0.5
    assert np.all(np.diff(vals[strict]) > 0)
    assert vals[0] == pytest.approx(f2_ref(-1.0), rel=1e-13)


# ----------------------------------------------------------------------------- eq. (54)


def test_maxwell_reciprocity_of_any_radial_law_symbolic():
    """Lemma (sympy, for an arbitrary scalar law g): a radial effort e(q) = g(|q|) q/|q|
    satisfies d e_i/d q_j = d e_j/d q_i (eq. 54), being the gradient of V = int_0^|q| g.
    The next test shows the library's PE law is radial, so the lemma covers it."""
    q = sp.symbols("q1:4", real=True)
    g = sp.Function("g")
    r = sp.sqrt(sum(qi ** 2 for qi in q))
    e = [g(r) * qi / r for qi in q]
    for i in range(3):
        for j in range(i + 1, 3):
            assert sp.simplify(sp.diff(e[i], q[j]) - sp.diff(e[j], q[i])) == 0, (i, j)
    s = sp.symbols("s", positive=True)
    V = sp.Integral(g(s), (s, 0, r))
    for i in range(3):
        assert sp.simplify(sp.diff(V, q[i]) - e[i]) == 0


def test_parallel_element_law_in_code_is_radial():
    """The library's PE effort is parallel to q and its size depends on |q| only (the
    lemma's hypothesis): same |e| for q rotated anywhere, e x q = 0."""
    m, _, parts, _ = _one_muscle_model(a0=0.0)
    qs = ca.SX.sym("q", 3)
    ef = ca.Function("e", [qs], [parts["PE"].law(qs, None)])
    rng = np.random.default_rng(11)
    for _ in range(5):
        qv = rng.normal(size=3) * 0.1
        e = np.array(ef(qv)).ravel()
        assert np.linalg.norm(np.cross(e, qv)) <= 1e-13 * np.linalg.norm(e) * np.linalg.norm(qv)
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        assert np.linalg.norm(np.array(ef(rot @ qv)).ravel()) == pytest.approx(np.linalg.norm(e), rel=1e-13)


def test_parallel_element_law_in_code_is_eq53_and_reciprocal():
    """The C element the library builds: its effort is eq. (53), its CasADi Jacobian is
    symmetric (Maxwell), and it is the gradient of f0 * int_0^|q| f3(s/l0) ds."""
    m, _, parts, _ = _one_muscle_model(a0=0.0)
    law = parts["PE"].law
    f0, ln = 100.0, 0.25
    qs = ca.SX.sym("q", 3)
    e_sym = law(qs, None)
    Jf = ca.Function("J", [qs], [ca.jacobian(e_sym, qs)])
    ef = ca.Function("e", [qs], [e_sym])
    rng = np.random.default_rng(7)
    for _ in range(5):
        qv = rng.normal(size=3)
        qv *= rng.uniform(0.8, 1.4) * ln / np.linalg.norm(qv)
        r = np.linalg.norm(qv)
        e_hand = f0 * f3_ref(r / ln) * qv / r
        assert np.allclose(np.array(ef(qv)).ravel(), e_hand, rtol=1e-13, atol=1e-13)
        Jn = np.array(Jf(qv))
        assert np.max(np.abs(Jn - Jn.T)) <= 1e-12 * np.max(np.abs(Jn))
        # gradient of the stored energy, by central differences of a quadrature
        V = lambda q: f0 * quad(lambda s: f3_ref(s / ln), 0.0, np.linalg.norm(q),
                                epsabs=1e-14, epsrel=1e-13)[0]
        h = 1e-6
        g = [(V(qv + h * ei) - V(qv - h * ei)) / (2 * h) for ei in np.eye(3)]
        assert np.allclose(g, e_hand, rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------ one muscle, one body
MASS = 2.0
INERTIA = np.diag([0.01, 0.02, 0.015])
COM = np.array([0.01, -0.02, 0.0])
ORIGIN0 = np.array([0.05, -0.3, 0.02])
R_B = np.array([0.03, 0.04, -0.01])       # insertion, body frame (off the COM)
R_A = np.zeros(3)                         # origin on the ground
GRAV = np.array([0.0, -9.81, 0.0])
F0, L_NORM = 100.0, 0.25                  # l_norm != l_ref so x = 1.088 at t = 0
P0 = np.array([0.2, 0.5, -0.1])           # initial linear momentum (kg m/s)
H0 = np.array([0.001, -0.002, 0.0005])    # initial angular momentum, body axes


def _one_muscle_model(a0=0.15, kp=0.5, kv=0.2, gravity=GRAV):
    """A rigid body hanging from the ground by one Hill muscle (no dampers, no joint)."""
    m = Model("one_muscle")
    ground = Ground(m)
    bob = RigidBody(m, "bob", MASS, INERTIA, com=COM, origin0=ORIGIN0, gravity=gravity)
    ab0 = bob.position(R_B) - ground.position(R_A)
    spec = MuscleSpec(ground, R_A, bob, R_B, F0, L_NORM, ab0)
    parts = hill_muscle(m, "mu", spec, ReflexLaw(a0, kp, kv))
    return m, bob, parts, ab0


def _kinematics(ds):
    """Insertion point position and velocity rebuilt from the body's states."""
    p = ds["state:bob.m"].values
    h = ds["state:bob.J"].values
    quat = ds["state:bob.attitude"].values
    xg = ds["state:bob.position"].values
    pos, vel = [], []
    for k in range(len(ds.time)):
        R = np_quat_to_matrix(quat[k])
        w_body = np.linalg.solve(INERTIA, h[k])
        pos.append(xg[k] + R @ (R_B - COM))
        vel.append(p[k] / MASS + R @ np.cross(w_body, R_B - COM))
    return np.array(pos), np.array(vel)


def _hand_muscle(pos_b, vel_b, a0, kp, kv, l_ref):
    """Eqs. (38)-(40), (56)-(57) by hand from the attachment kinematics (A fixed at 0)."""
    ab = pos_b - R_A
    l = np.linalg.norm(ab, axis=-1)
    u = ab / l[..., None]
    ldot = np.sum(u * vel_b, axis=-1)
    x, v = l / L_NORM, ldot / VMAX
    a = np.clip(a0 + kp * (l - l_ref) / L_NORM + kv * v, 0, 1)
    F1 = np.array([f1_ref(xx) for xx in np.atleast_1d(x)])
    F2 = np.array([f2_ref(vv) for vv in np.atleast_1d(v)])
    F3 = np.array([f3_ref(xx) for xx in np.atleast_1d(x)])
    F_ce, F_pe = F0 * F1 * F2 * a, F0 * F3
    if np.ndim(l) == 0:    # one sample: plain numbers
        F_ce, F_pe = F_ce.item(), F_pe.item()
    return dict(l=l, u=u, ldot=ldot, a=a, F_ce=F_ce, F_pe=F_pe)


def test_one_muscle_forces_at_t0_by_hand():
    """Newton-Euler at t = 0 with the muscle force computed by hand: the momentum rates
    of the body equal gravity + (-F u) and the moment of -F u about the COM."""
    a0, kp, kv = 0.15, 0.5, 0.2
    m, bob, parts, ab0 = _one_muscle_model(a0, kp, kv)
    eq = generate(m)
    x0 = {"bob.m": P0, "bob.J": H0}
    xv = eq.state_vector(x0)
    xdot = np.array(eq.function()(0.0, xv, np.zeros(eq.u.numel()), eq.p_default)).ravel()
    # by hand: R0 = I, so body and reference axes agree at t = 0
    w = np.linalg.solve(INERTIA, H0)
    vB = P0 / MASS + np.cross(w, R_B - COM)
    hand = _hand_muscle(ab0, vB, a0, kp, kv, np.linalg.norm(ab0))
    assert abs(hand["ldot"]) > 0.1        # the muscle really is lengthening/shortening
    assert 0 < hand["a"] < 1
    F = float(hand["F_ce"] + hand["F_pe"])
    force_on_B = -F * hand["u"]           # pulls B towards A
    pdot = xdot[eq.state_slices["bob.m"]]
    hdot = xdot[eq.state_slices["bob.J"]]
    assert np.allclose(pdot, MASS * GRAV + force_on_B, rtol=1e-12, atol=1e-12)
    hdot_hand = np.cross(R_B - COM, force_on_B) - np.cross(w, H0)
    assert np.allclose(hdot, hdot_hand, rtol=1e-12, atol=1e-14)
    # the C state is AB (eq. 52) and its rate the relative velocity v_B - v_A
    assert np.allclose(xdot[eq.state_slices["mu.PE"]], vB, rtol=1e-13, atol=1e-15)
    # model outputs: length, activation, lengthening speed (flow of the C bond)
    ds = simulate(eq, 1e-3, n_out=2, x0=x0, outputs=["mu.length", "mu.a",
                                                     f"{parts['PE'].p.bond.name}.f"])
    assert ds["mu.length"].values[0] == pytest.approx(float(hand["l"]), rel=1e-14)
    assert ds["mu.a"].values[0] == pytest.approx(float(hand["a"]), rel=1e-13)
    vrel = ds[f"{parts['PE'].p.bond.name}.f"].values[0]
    assert float(vrel @ hand["u"]) == pytest.approx(float(hand["ldot"]), rel=1e-12)


def test_one_muscle_tension_output_is_total_force():
    """(Found in this session: the output was f0 f3 alone, 3.19 N here; fixed since.)"""
    a0, kp, kv = 0.15, 0.5, 0.2
    m, bob, parts, ab0 = _one_muscle_model(a0, kp, kv)
    eq = generate(m)
    ds = simulate(eq, 1e-3, n_out=2, x0={"bob.m": P0, "bob.J": H0}, outputs=["mu.tension"])
    w = np.linalg.solve(INERTIA, H0)
    vB = P0 / MASS + np.cross(w, R_B - COM)
    hand = _hand_muscle(ab0, vB, a0, kp, kv, np.linalg.norm(ab0))
    F = hand["F_ce"] + hand["F_pe"]   # 14.03 N, of which f0 f3(x) = 3.19 N passive
    assert ds["mu.tension"].values[0] == pytest.approx(F, rel=1e-10)


def _short_run(a0=0.15, kp=0.5, kv=0.2, t_end=0.6, n=3001, gravity=GRAV):
    m, bob, parts, ab0 = _one_muscle_model(a0, kp, kv, gravity)
    eq = generate(m)
    names = [parts["CE"].p.bond.name, parts["PE"].p.bond.name]
    ds = simulate(eq, t_end, n_out=n, x0={"bob.m": P0, "bob.J": H0},
                  outputs=["mu.*", "bob.*.energy"] + [f"{b}.power" for b in names],
                  rtol=1e-11, atol=1e-13)
    return ds, parts, ab0, names


def test_muscle_work_integrator_is_eq55():
    """W = int (F_CE - F_PE) . (v_B - v_A) dt, with every factor rebuilt from the body's
    states (positions, attitude, momenta) and the Hill law typed here."""
    a0, kp, kv = 0.15, 0.5, 0.2
    ds, parts, ab0, _ = _short_run(a0, kp, kv)
    pos, vel = _kinematics(ds)
    hand = _hand_muscle(pos, vel, a0, kp, kv, np.linalg.norm(ab0))
    # the run exercises the nonlinear law: x spans ~1.04-1.13, a varies with the reflex
    assert np.ptp(hand["l"]) / L_NORM > 0.05 and np.ptp(hand["a"]) > 0.03
    F_ce_vec = -hand["F_ce"][:, None] * hand["u"]     # eq. (48)
    F_pe_vec = -hand["F_pe"][:, None] * hand["u"]     # eq. (49)
    integrand = np.sum((F_ce_vec - F_pe_vec) * vel, axis=1)
    W_hand = cumulative_trapezoid(integrand, ds.time.values, initial=0.0)
    W = ds["mu.work.x"].values
    scale = np.max(np.abs(W))
    assert scale > 0.1
    # trapezoid error ~ dt^2/12 * T * max|W''| ~ 1e-7 J for dt = 2e-4 s
    assert np.max(np.abs(W - W_hand)) < 1e-5 * scale


def test_energy_balance_one_active_muscle():
    """No dampers: d(kinetic + gravity potential) = power the muscle delivers to the
    skeleton = P(out of MSe) - P(into C); and, counting the C element's stored energy
    f0 int f3(l/l_n) dl, d(kinetic + gravity + C) = work of the MSe alone."""
    a0, kp, kv = 0.15, 0.5, 0.2
    ds, parts, ab0, (b_ce, b_pe) = _short_run(a0, kp, kv)
    t = ds.time.values
    p = ds["state:bob.m"].values
    h = ds["state:bob.J"].values
    xg = ds["state:bob.position"].values
    KE = np.sum(p * p, 1) / (2 * MASS) + 0.5 * np.sum(h * np.linalg.solve(INERTIA, h.T).T, 1)
    Vg = -MASS * xg @ GRAV
    E = KE + Vg
    P_ce = ds[f"{b_ce}.power"].values     # bond CE -> junction: power out of the MSe
    P_pe = ds[f"{b_pe}.power"].values     # bond junction -> C: power into the C
    W_skel = cumulative_trapezoid(P_ce - P_pe, t, initial=0.0)
    swing = np.ptp(E)
    assert swing > 0.05
    # measured 3.5e-7 J of a 0.54 J swing (trapezoid error of the power integral)
    assert np.max(np.abs((E - E[0]) - W_skel)) < 3e-6 * swing
    # C stored energy by quadrature along the integrated length
    l = ds["mu.length"].values
    l_0 = l[0]
    Ec = np.array([F0 * quad(lambda s: f3_ref(s / L_NORM), l_0, li, epsabs=1e-14)[0] for li in l[::10]])
    W_ce = cumulative_trapezoid(P_ce, t, initial=0.0)[::10]
    assert np.max(np.abs((E - E[0])[::10] + Ec - W_ce)) < 3e-6 * swing
    # and the body energies the engine reports agree with the ones rebuilt here
    assert np.allclose(ds["bob.m.energy"].values + ds["bob.J.energy"].values, KE, rtol=1e-10)


def _one_muscle_with_activation_dynamics(a0, a_init):
    m = Model("one_muscle_act")
    ground = Ground(m)
    bob = RigidBody(m, "bob", MASS, INERTIA, com=COM, origin0=ORIGIN0, gravity=GRAV)
    ab0 = bob.position(R_B) - ground.position(R_A)
    spec = MuscleSpec(ground, R_A, bob, R_B, F0, L_NORM, ab0)
    parts = hill_muscle(m, "mu", spec, ReflexLaw(a0, 0.0, 0.0),
                        MuscleOptions(activation_dynamics=True, a_init=a_init))
    return generate(m), parts


@pytest.mark.parametrize("a0, a_init, tau", [(0.3, 0.0, 0.010), (0.1, 0.5, 0.040)])
def test_activation_dynamics_first_order(a0, a_init, tau):
    """With kp = kv = 0 the excitation is the constant a0, so a' = (a0 - a)/tau has the
    solution a0 + (a_init - a0) e^(-t/tau): tau = 10 ms rising, 40 ms falling."""
    eq, parts = _one_muscle_with_activation_dynamics(a0, a_init)
    ds = simulate(eq, 0.1, n_out=101, rtol=1e-11, atol=1e-13, outputs=["mu.*"])
    t = ds.time.values
    a = ds["state:mu.activation_state"].values[:, 0]
    assert np.allclose(a, a0 + (a_init - a0) * np.exp(-t / tau), rtol=0, atol=1e-8)
    # the contractile force uses this lagging activation (Newton at t = 0: a = a_init)
    xv = eq.state_vector({})
    xdot = np.array(eq.function()(0.0, xv, np.zeros(eq.u.numel()), eq.p_default)).ravel()
    hand = _hand_muscle(ORIGIN0 + R_B, np.zeros(3), a_init, 0.0, 0.0, 1.0)
    F = hand["F_pe"] + F0 * f1_ref(hand["l"] / L_NORM) * f2_ref(0.0) * a_init
    assert np.allclose(xdot[eq.state_slices["bob.m"]], MASS * GRAV - F * hand["u"], rtol=1e-12)


def test_activation_output_is_the_activation_with_dynamics():
    eq, parts = _one_muscle_with_activation_dynamics(0.3, 0.0)
    ds = simulate(eq, 0.05, n_out=6, rtol=1e-10, atol=1e-12, outputs=["mu.a"])
    assert np.allclose(ds["mu.a"].values, ds["state:mu.activation_state"].values[:, 0],
                       atol=1e-12)


# ----------------------------------------------------------------------------- reflex


def test_reflex_saturates_at_0_and_1():
    for kp, kv in ((1.0, 0.0), (0.5, 2.0)):
        assert reflex_activation(0.3, 100.0, 0.0, kp, kv) == 1.0
        assert reflex_activation(0.3, -100.0, 0.0, kp, kv) == 0.0
        assert reflex_activation(0.3, 0.0, 50.0, kp, kv) == (1.0 if kv else 0.3)
        assert float(reflex_activation(0.3, ca.DM(100.0), 0.0, kp, kv)) == 1.0
        assert float(reflex_activation(0.3, ca.DM(-100.0), 0.0, kp, kv)) == 0.0
    # inside the band it is the linear law a0 + kp x + kv v (eq. 57)
    assert reflex_activation(0.3, 0.1, 0.05, 1.25, 0.4) == pytest.approx(0.3 + 0.125 + 0.02)


def test_smooth_clip_tends_to_hard_clip_numpy():
    """softplus_s(z) - max(z, 0) lies in (0, s ln 2], largest at the kink, so the smooth
    clip is within s ln 2 of the hard one and the gap closes linearly in s."""
    z = np.concatenate([np.linspace(-3, 4, 7001), [0.0, 1.0]])
    hard = np.clip(z, 0, 1)
    gaps = []
    for s in (0.1, 0.01, 0.001, 1e-4):
        soft = clip(z, smooth=s)
        assert np.all(np.isfinite(soft))
        gap = np.max(np.abs(soft - hard))
        assert gap <= s * math.log(2) * (1 + 1e-9) + 1e-15
        assert gap >= 0.99 * s * math.log(2)       # attained at the kinks z = 0, 1
        gaps.append(gap)
    assert np.allclose(np.array(gaps[:-1]) / np.array(gaps[1:]), 10.0, rtol=1e-3)


def test_smooth_clip_tends_to_hard_clip_casadi():
    """Same bound for the CasADi branch, including z/s far beyond exp's range (found in
    this session: s log1p(exp(z/s)) gave clip(0.8, s=1e-3) = inf; fixed since)."""
    zs = ca.SX.sym("z")
    for s in (0.1, 0.01, 0.001):
        fn = ca.Function("c", [zs], [clip(zs, smooth=s)])
        dfn = ca.Function("d", [zs], [ca.jacobian(clip(zs, smooth=s), zs)])
        for z in (-3.0, 0.0, 0.5, 0.8, 1.0, 4.0, 10.0, 1e4):
            val = float(fn(z))
            assert np.isfinite(val)
            assert abs(val - min(max(z, 0.0), 1.0)) <= s * math.log(2) * (1 + 1e-9)
            assert val == pytest.approx(float(clip(np.float64(z), smooth=s)), abs=1e-14)
            # slope = sigma(z/s) - sigma((z - 1)/s), sigma the logistic function
            sig = lambda u: 0.5 * (1 + math.tanh(u / 2))
            assert float(dfn(z)) == pytest.approx(sig(z / s) - sig((z - 1) / s), abs=1e-12)


def test_zero_reflex_at_reference_posture():
    """At the reference posture and at rest the stretch and lengthening speed are zero, so
    a = a0 whatever kp, kv (eq. 56-57 with x read as stretch from the reference)."""
    pm = build_pilot_model()
    eq = pm.equations()
    ds = simulate(eq, 1e-3, n_out=2, x0=pm.initial_state(0.0),
                  params={"a0": np.full(len(pm.muscles), 0.3), "kp": 1.0, "kv": 1.0},
                  outputs=["*.a"])
    a = np.array([ds[f"{mu['name']}.a"].values[0] for mu in pm.muscles])
    assert a.size == 16
    # not bit-exact: the pose solver (SLSQP) returns joint rotations of ~1e-12 rad at the
    # reference, i.e. stretches of ~1e-12; kp = 1 passes them straight to a
    assert np.max(np.abs(a - 0.3)) < 1e-10


# ----------------------------------------------------------------------------- full model


def _attachment(pm, ds, k, body, r):
    """Reference-frame position of body point r at sample k, from pose states only."""
    r = np.asarray(r, float)
    if body == "airframe":
        return r
    b = pm.bodies[body]
    xg = ds[f"state:{b.pos.name}"].values[k]
    if body == "stick":
        theta = float(ds[f"state:{pm.stick_state}"].values[k, 0])
        R = np_rotvec_matrix(np.asarray(b.axis) * theta)
    else:
        R = np_quat_to_matrix(ds[f"state:{b.att.name}"].values[k])
    return xg + R @ (r - b.com)


@pytest.fixture(scope="module")
def free_run():
    pm = build_pilot_model()
    eq = pm.equations()
    ds = simulate(eq, 2.0, n_out=41, x0=pm.initial_state(0.02),
                  params={"a0": np.full(16, 0.05), "kp": 0.5}, outputs=["*.length"])
    return pm, ds


def test_integrated_muscle_length_does_not_drift(free_run):
    """Eq. (52): the C state is the integral of v_B - v_A; after 2 s it still equals the
    distance between the attachment points rebuilt from COM positions and attitudes."""
    pm, ds = free_run
    moved = 0.0
    worst = 0.0
    for mu in pm.muscles:
        spec = mu["muscle"]
        L = ds[f"{mu['name']}.length"].values
        for k in range(len(ds.time)):
            a = _attachment(pm, ds, k, spec.origin_body, spec.origin)
            b = _attachment(pm, ds, k, spec.insertion_body, spec.insertion)
            worst = max(worst, abs(np.linalg.norm(b - a) - L[k]))
        moved = max(moved, np.ptp(L))
    assert moved > 1e-4          # the arm really moved (lengths changed by > 0.1 mm)
    assert worst < 1e-6


def _bond_power_into(ds, element):
    """Power into `element` through its one port (half-arrow convention), summed over
    the bond's components."""
    b = element.p.bond
    p = ds[f"{b.name}.power"].values
    p = p.sum(axis=1) if p.ndim > 1 else p
    return p if b.head.element.name == element.name else -p


def _assert_full_model_energy_balance(pm, params, t_end=2.0, n=2001):
    """The whole arm + stick, equations with bond outputs, free response from a stick
    deflection. Independent reference: the bond-graph energy balance, rebuilt here from
    the graph's own bond powers and storage energies,

        E(t) - E(0) = int [ P_gravity + sum_muscles (P_CE out - P_PE in) - P_R ] dt,

    E = kinetic energy of every I + stored energy of every C that has an energy law (the
    joint, stick and pivot springs; the muscles' parallel elements have none, so their
    power is counted as part of the muscle's work on the skeleton). The airframe's flow
    sources and the zero inputs (airframe acceleration, grip force) must deliver nothing.
    Each muscle's work state is eq. (55), W' = P(CE out) + P(PE in), checked against the
    same bond powers. Returns the stick angle history."""
    m = pm.model
    eq = generate(m)                       # with bond power outputs
    t = np.linspace(0.0, t_end, n)
    ds = simulate(eq, t_grid=t, x0=pm.initial_state(0.02), params=params,
                  outputs=["*.energy", "*.power"], rtol=1e-10, atol=1e-12)
    els = list(m.elements.values())
    pe_names = {mu["PE"].name for mu in pm.muscles}
    ce_names = {mu["CE"].name for mu in pm.muscles}
    storages = [el for el in els if el.kind in ("C", "I") and el.name not in pe_names]
    assert all(f"{el.name}.energy" in ds for el in storages)
    E = sum(ds[f"{el.name}.energy"].values for el in storages)
    P_grav = sum(-_bond_power_into(ds, el) for el in els if el.kind == "Se")
    P_mus = sum(-_bond_power_into(ds, mu["CE"]) - _bond_power_into(ds, mu["PE"])
                for mu in pm.muscles)
    P_dis = sum(_bond_power_into(ds, el) for el in els if el.kind == "R")
    idle = [el for el in els if el.kind in ("MSe", "Sf") and el.name not in ce_names]
    P_idle = sum(np.abs(_bond_power_into(ds, el)) for el in idle)
    assert np.all(P_dis > -1e-12)                 # linear dampers only dissipate
    scale = trapezoid(np.abs(P_grav) + np.abs(P_mus) + P_dis, t)
    assert scale > 0.5                            # energy really flowed (about 1.8 J)
    assert trapezoid(P_idle, t) < 1e-9 * scale
    W = cumulative_trapezoid(P_grav + P_mus - P_dis, t, initial=0.0)
    # trapezoid with h = 1 ms: measured ~5e-5 of the scale; a sign error on any bond or a
    # lost storage is O(1) of it
    assert np.max(np.abs(E - E[0] - W)) < 3e-4 * scale
    for mu in pm.muscles:
        w = ds[f"state:{mu['name']}.work"].values.reshape(len(t))
        w_bonds = cumulative_trapezoid(-_bond_power_into(ds, mu["CE"]) + _bond_power_into(ds, mu["PE"]),
                                       t, initial=0.0)
        assert np.max(np.abs(w - w[0] - w_bonds)) < 3e-4 * scale
    return ds[f"state:{pm.stick_state}"].values[:, 0]


def _state_count(pm):
    """States of the built pilot, derived from its parts (not read from the equations):
    the stick is a hinged body (axis momentum 1 + hinge spring angle 1 + COM position 3);
    the soft pivot is a 3-D C; each free rigid body (humerus, forearm) has angular
    momentum 3 + attitude quaternion 4 + COM position 3; each joint spring stores its
    relative attitude as a quaternion (4); each muscle has its path vector AB (3, the PE
    state of eq. 52) and its work integrator (1)."""
    free_bodies = [b for b in pm.bodies if b not in ("airframe", "stick")]
    return (1 + 1 + 3) + 3 * pm.soft_pivot + 10 * len(free_bodies) \
        + 4 * len(pm.joint_springs) + (3 + 1) * len(pm.muscles)


def test_full_model_free_response_16_muscles():
    pm = build_pilot_model()
    assert len(pm.muscles) == 16
    assert pm.equations().nx == _state_count(pm) == 8 + 2 * 10 + 3 * 4 + 16 * 4
    th = _assert_full_model_energy_balance(pm, {"a0": np.full(16, 0.05), "kp": 0.5})
    assert np.max(np.abs(th)) < 0.2          # stays a small oscillation about the trim


def test_full_model_with_deltoid_19_muscles():
    params = load_pilot(overrides={"muscles": {k: {"enabled": True}
                                               for k in ("DELT1", "DELT2", "DELT3")}})
    pm = build_pilot_model(params)
    assert len(pm.muscles) == 19
    assert [m["label"] for m in pm.muscles[-3:]] == ["DELT1", "DELT2", "DELT3"]
    assert pm.equations().nx == _state_count(pm)
    th = _assert_full_model_energy_balance(pm, {"a0": np.full(19, 0.05)})
    assert np.max(np.abs(th)) < 0.2
