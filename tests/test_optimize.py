"""Muscle activations by minimising eq. (59): the cost against a trapezoid integral of a
simulation, its CVODES/CasADi gradient against finite differences, and both optimisation
methods (the chapter's Nelder-Mead on |sin p| and bounded L-BFGS-B with the exact
gradient) on a small antagonist pair whose optimum is known by symmetry."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.optimize import minimize, minimize_scalar

from pilotbdft.analysis.compiled import free_integrator
from pilotbdft.analysis.activations.optimize import CostFunction, optimize_activations
from pilotbdft.bondgraph import Model, generate, simulate
from pilotbdft.bondgraph.operations import soften
from pilotbdft.mechanics import Ground, HingedBody
from pilotbdft.mechanics.bodies import Hinge, MassProperties
from pilotbdft.mechanics.rotations import np_rotvec_matrix
from pilotbdft.physiology import hill_muscle
from pilotbdft.physiology.muscle import MuscleSpec, ReflexLaw
from pilotbdft.pilot.assembly import build_pilot_model


# --------------------------------------------------------------------- the pilot's J


@pytest.fixture(scope="module")
def smooth_pilot():
    return build_pilot_model(smooth_clip=0.01)


@pytest.fixture(scope="module")
def tight_cost(smooth_pilot):
    """J(a0) for kp = 0.5 over T = 2 s, integrated at rtol 1e-9: central differences of
    the default rtol 1e-6 are noise-dominated (~1e-6 J / h, measured up to 1e-2 relative
    with h = 1e-4)."""
    return CostFunction(smooth_pilot, kp=0.5, T=2.0, rtol=1e-9, atol=1e-11)


def test_cost_is_eq59_of_a_simulation(smooth_pilot, tight_cost):
    """J = int |x - x_d|^2 + (sum W_i)^2 dt rebuilt from a plain simulation: joint rotation
    vectors 2 vec(q_dev) and the stick angle (x_d = 0), work states summed."""
    pm = smooth_pilot
    eq = pm.equations()
    a0 = np.linspace(0.05, 0.2, 16)
    # the reflex is measured about the operating point of a0 (the default reading)
    l_op = tight_cost.reflex_lengths(a0)
    ds = simulate(eq, 2.0, n_out=2001, x0=pm.initial_state(0.02),
                  params={"a0": a0, "kp": 0.5, "l_op": l_op}, rtol=1e-9, atol=1e-11, outputs=[])
    dev2 = sum(np.sum((2 * ds[f"state:{pm.joint_springs[j].name}"].values[:, 1:4]) ** 2, 1)
               for j in ("shoulder", "elbow", "wrist"))
    dev2 = dev2 + ds[f"state:{pm.stick_state}"].values[:, 0] ** 2
    W = sum(ds[f"state:{mu['work'].name}"].values[:, 0] for mu in pm.muscles)
    J_hand = trapezoid(dev2 + W ** 2, ds.time.values)
    assert tight_cost(a0) == pytest.approx(J_hand, rel=1e-5)
    assert np.max(np.abs(W)) > 0.1        # the work term is not negligible here


def test_cost_gradient_against_central_differences(smooth_pilot, tight_cost):
    """Adjoint gradient (value_and_grad) vs central differences (h = 1e-3, on the tight
    cost) at a random a0 in [0.05, 0.2], for the tight cost and for the default-tolerance
    cost users get. Truncation error h^2 J'''/6 is ~1e-5 relative here."""
    rng = np.random.default_rng(2024)
    a0 = rng.uniform(0.05, 0.2, 16)
    default = CostFunction(smooth_pilot, kp=0.5, T=2.0)
    J, g = tight_cost.value_and_grad(a0)
    J_d, g_d = default.value_and_grad(a0)
    assert J_d == pytest.approx(J, rel=1e-5)
    h = 1e-3
    errs = []
    for k in (0, 5, 10, 13, 15):
        e = np.zeros(16)
        e[k] = h
        fd = (tight_cost(a0 + e) - tight_cost(a0 - e)) / (2 * h)
        assert abs(fd) > 1e-3 * np.max(np.abs(g))      # a component that matters
        errs.append((abs(g[k] - fd) / abs(fd), abs(g_d[k] - fd) / abs(fd)))
    # measured: <= 2e-5 (tight), <= 2e-5 (default tolerance)
    assert np.max(errs) < 1e-3, errs


# ------------------------------------------------------------- a symmetric antagonist pair
L_TIP, D_ORIG, COM = 0.3, 0.2, np.array([0.0, 0.2, 0.0])
TIP = np.array([0.0, L_TIP, 0.0])
ORIGINS = [np.array([0.0, L_TIP, -D_ORIG]), np.array([0.0, L_TIP, D_ORIG])]
THETA0, T_COST, P_WORK = 0.1, 1.0, 0.1


@pytest.fixture(scope="module")
def antagonists():
    """A bar hinged about x (soft pivot), its tip held by two identical muscles from
    ground points at +-D along z, perpendicular to the bar at rest. Reflecting z -> -z
    maps theta -> -theta and swaps the muscles, so the cost summed over the starts
    +theta0 and -theta0 is symmetric in (a1, a2)."""
    m = Model("antagonists")
    ground = Ground(m)
    bar = HingedBody(m, "bar", MassProperties(1.0, np.diag([0.01, 0.001, 0.01]), COM),
                     Hinge((1, 0, 0), np.zeros(3), stiffness=1.0, damping=0.05))
    pivot = m.bond(ground.point("pivot"), bar.point("pivot", np.zeros(3)))
    soften(m, pivot, 1e5, 60.0, name="pivot_soft")
    a0 = m.param("a0", [0.0, 0.0])
    mus = [hill_muscle(m, f"mu{i + 1}", MuscleSpec(ground, o, bar, TIP, 50.0, D_ORIG, TIP - o),
                       ReflexLaw(a0[i]))
           for i, o in enumerate(ORIGINS)]
    eq = generate(m, bond_outputs=False)

    def x0(theta):
        R = np_rotvec_matrix(np.array([1.0, 0.0, 0.0]) * theta)
        d = {"bar.spring": theta, "bar.position": R @ COM}
        d.update({mu["PE"].name: R @ TIP - o for mu, o in zip(mus, ORIGINS)})
        return eq.state_vector(d)

    theta = eq.x[eq.state_slices["bar.spring"]]
    W = sum(eq.x[eq.state_slices[mu["work"].name]] for mu in mus)
    a = ca.MX.sym("a", 2)
    fns, costs = {}, {}
    for fwd in (False, True):
        F = free_integrator(eq, np.array([0.0, T_COST]), 1e-8, 1e-10,
                            quadrature=theta ** 2 + P_WORK * W ** 2, forward_ad=fwd)
        costs[fwd] = F(x0=x0(THETA0), p=a)["qf"] + F(x0=x0(-THETA0), p=a)["qf"]
        fns[fwd] = ca.Function("Jg", [a], [costs[fwd], ca.gradient(costs[fwd], a)])
    value = ca.Function("J", [a], [costs[False]])

    def fg(x):
        try:
            val, g = fns[False](x)        # adjoint
        except RuntimeError:              # as CostFunction does: forward sensitivities
            val, g = fns[True](x)
        return float(val), np.array(g).ravel()

    return dict(eq=eq, x0=x0, J=lambda x: float(value(np.asarray(x, float))), fg=fg,
                mus=mus, integrand=(theta, W))


def test_antagonist_cost_symmetric_and_gradient(antagonists):
    J, fg = antagonists["J"], antagonists["fg"]
    for x in ([0.1, 0.3], [0.02, 0.2], [0.0, 0.7]):
        assert J(x) == pytest.approx(J(x[::-1]), rel=1e-7)
    x = np.array([0.08, 0.03])
    val, g = fg(x)
    for k in range(2):
        e = np.zeros(2)
        e[k] = 1e-4
        fd = (J(x + e) - J(x - e)) / 2e-4
        assert g[k] == pytest.approx(fd, rel=1e-5)


def test_both_methods_find_the_symmetric_optimum(antagonists):
    J, fg = antagonists["J"], antagonists["fg"]
    # the optimum restricted to a1 = a2, by a bounded scalar search (a third route)
    diag = minimize_scalar(lambda s: J([s, s]), bounds=(0.0, 0.5), method="bounded",
                           options={"xatol": 1e-7})
    a_star, J_star = diag.x, diag.fun
    assert 0.02 < a_star < 0.2             # interior: both terms of J matter
    assert J([0, 0]) > 1.5 * J_star and J([0.5, 0.5]) > 1.2 * J_star
    # the chapter's method: Nelder-Mead on p, a = |sin p|, from a = 0
    nm = minimize(lambda p: J(np.abs(np.sin(p))), np.zeros(2), method="Nelder-Mead",
                  options={"maxfev": 300, "xatol": 1e-5, "fatol": 1e-12, "adaptive": True})
    a_nm = np.abs(np.sin(nm.x))
    # bounded L-BFGS-B with the exact (CVODES sensitivity) gradient, from an asymmetric start
    lb = minimize(fg, np.array([0.3, 0.02]), jac=True, method="L-BFGS-B",
                  bounds=[(0, 1)] * 2, options={"ftol": 1e-13, "gtol": 1e-9})
    for a_opt, J_opt in ((a_nm, nm.fun), (lb.x, lb.fun)):
        assert abs(a_opt[0] - a_opt[1]) < 1e-4, a_opt       # symmetric
        assert np.allclose(a_opt, a_star, atol=2e-4), (a_opt, a_star)
        assert J_opt == pytest.approx(J_star, rel=1e-7)
        assert J_opt <= J_star * (1 + 1e-9)                   # the off-diagonal adds nothing
    assert abs(nm.fun - lb.fun) < 1e-7 * J_star


def test_adjoint_gradient_of_a_settled_response(antagonists):
    """Adjoint (backward CVODES) gradient over a horizon on which the response settles,
    against forward sensitivities and central differences. (Found in this session: the
    backward solve died with CV_TOO_MUCH_WORK here; fixed by linear_solver='csparse'.)"""
    eq, x0 = antagonists["eq"], antagonists["x0"]
    theta, W = antagonists["integrand"]
    a = ca.MX.sym("a", 2)
    fns = []
    for fwd in (False, True):
        F = free_integrator(eq, np.array([0.0, 3.0]), 1e-8, 1e-10, quadrature=theta ** 2,
                            forward_ad=fwd)
        J = F(x0=x0(-THETA0), p=a)["qf"]
        fns.append(ca.Function("J", [a], [J, ca.gradient(J, a)]))
    x = np.array([0.1, 0.3])
    _, g_adj = fns[0](x)
    _, g_fwd = fns[1](x)
    g_adj, g_fwd = np.array(g_adj).ravel(), np.array(g_fwd).ravel()
    h = 1e-4
    fd = [(float(fns[1](x + h * e)[0]) - float(fns[1](x - h * e)[0])) / (2 * h) for e in np.eye(2)]
    assert np.allclose(g_adj, g_fwd, rtol=1e-5)
    assert np.allclose(g_adj, fd, rtol=1e-4)


# -------------------------------------------------------------------- the full model


@pytest.mark.slow
def test_both_methods_on_full_model():
    """Both methods on the full model (kp = 0.5, T = 6 s) reach the same J within 1 %.
    Measured: gradient J = 0.013613 (21 evaluations, 14 s), nelder-mead J = 0.013596
    (stops at maxfev = 3200, 150-230 s). (Found in this session: with the softplus clip
    of width 0.01 the gradient method's surrogate had an activation floor s ln 2 = 0.007
    at a0 = 0 and ended at hard-clip J = 0.01729, 27 % above nelder-mead; the default
    width is now 1e-3.)"""
    pm = build_pilot_model()
    grad = optimize_activations(pm, "gradient", kp=0.5)
    nm = optimize_activations(pm, "nelder-mead", kp=0.5)
    msg = (f"gradient J = {grad.J:.6g} ({grad.evaluations} evaluations, {grad.wall_time_s:.0f} s); "
           f"nelder-mead J = {nm.J:.6g} ({nm.evaluations} evaluations, {nm.wall_time_s:.0f} s, "
           f"best seen {min(nm.history):.6g})")
    assert abs(grad.J - nm.J) <= 0.01 * min(grad.J, nm.J), msg
