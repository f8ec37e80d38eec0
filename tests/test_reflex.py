"""The reflex about the operating point (eq. 57, default reading).

* one muscle: the reflex stiffness of the linearised tension is, by hand from eqs.
  (39)-(40) and (57), dT/dl|reflex = f0 f1(l_op/l_norm) f2(0) kp / l_norm (half of it at
  a0 = 0, the kink of the clip: the describing-function gain of a one-sided kink);
* the pilot: at the operating point the stretch is zero and a = a0 for any kp, and it is
  an equilibrium of the model with the reflex on; the equilibrium's sensitivity to a0 by
  the implicit-function theorem against finite differences of settled equilibria.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.operating import equilibrium_sensitivity, operating_point
from pilotbdft.bondgraph import Model, generate
from pilotbdft.mechanics import Ground, RigidBody
from pilotbdft.physiology import hill_muscle
from pilotbdft.physiology.muscle import MuscleSpec, ReflexLaw
from pilotbdft.pilot.assembly import build_pilot_model

F0, L_NORM = 300.0, 0.25
R_A = np.array([0.0, 0.0, 0.0])
R_B = np.array([0.0, -0.28, 0.02])       # insertion, on the body
COM = np.array([0.0, -0.3, 0.0])


def f1_hand(x):
    return math.exp(-40 * (x - 0.95) ** 4 + (x - 0.95) ** 2)


F2_ISOMETRIC = 1.6 * (1 - math.exp(-1.1 + 0.1))   # f2(0), eq. (40)


def _tension_stiffness(a0, kp):
    """d tension / d l of a one-muscle model at rest with l_op = the current length."""
    m = Model("one")
    ground = Ground(m)
    bob = RigidBody(m, "bob", 1.0, np.diag([0.01, 0.01, 0.01]), com=COM, origin0=np.zeros(3))
    ab0 = bob.position(R_B) - ground.position(R_A)
    l_op = m.param("l_op", float(np.linalg.norm(ab0)), "m")
    hill_muscle(m, "mu", MuscleSpec(ground, R_A, bob, R_B, F0, L_NORM, ab0),
                ReflexLaw(a0, kp, 0.0, l_op=l_op))
    eq = generate(m)
    T = ca.Function("T", [eq.x, eq.p], [ca.jacobian(eq.outputs["mu.tension"], eq.x)])
    x0 = eq.state_vector()
    sl = eq.state_slices["mu.PE"]
    u = x0[sl] / np.linalg.norm(x0[sl])
    dT = np.array(T(x0, eq.param_vector())).ravel()
    return float(dT[sl] @ u), float(np.linalg.norm(ab0))


@pytest.mark.parametrize("a0", [0.3, 0.05])
def test_reflex_stiffness_matches_hand_linearisation(a0):
    """Inside the clip band the reflex adds f0 f1 f2(0) kp / l_norm to dT/dl."""
    kp = 1.25
    with_reflex, l = _tension_stiffness(a0, kp)
    without, _ = _tension_stiffness(a0, 0.0)
    hand = F0 * f1_hand(l / L_NORM) * F2_ISOMETRIC * kp / L_NORM
    assert with_reflex - without == pytest.approx(hand, rel=1e-10)


def test_reflex_stiffness_at_the_kink_is_half():
    """At a0 = 0 the stretch only activates on lengthening: a = kp max(x, 0). The linear
    term is half the one-sided slope (the fundamental of kp max(x, 0) for x = X sin wt is
    kp X / 2 at any amplitude); the linearisation reports exactly that."""
    kp = 1.25
    with_reflex, l = _tension_stiffness(0.0, kp)
    without, _ = _tension_stiffness(0.0, 0.0)
    hand = F0 * f1_hand(l / L_NORM) * F2_ISOMETRIC * kp / L_NORM
    assert with_reflex - without == pytest.approx(0.5 * hand, rel=1e-10)


@pytest.fixture(scope="module")
def pilot():
    return build_pilot_model()


def test_operating_point_zero_stretch_and_a_equals_a0(pilot):
    """For kp = 1.25, kv = 0.3 and a0 inside (0, 1): the lengths at the operating point
    are l_op (zero stretch), a = a0, and the state is an equilibrium of the reflex-on
    model (largest state rate ~ 0), while the reference-posture reading is not at a0."""
    eq = pilot.equations()
    a0 = np.linspace(0.02, 0.3, len(pilot.muscles))
    op = operating_point(pilot, eq.param_vector({"a0": a0, "kp": 1.25, "kv": 0.3}))
    assert op.reading == "operating_point"
    np.testing.assert_allclose(pilot.muscle_lengths(op.x), op.p[eq.param_slices["l_op"]],
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(op.activations, a0, atol=1e-12)
    assert op.rate < 1e-6
    assert op.share_active == 1.0
    ref = build_pilot_model(reflex_reference="reference")
    op_ref = operating_point(ref, ref.equations().param_vector({"a0": a0, "kp": 1.25}))
    assert np.max(np.abs(op_ref.activations - a0)) > 1e-3   # the sag is a stretch there


def test_equilibrium_sensitivity_against_finite_differences(pilot):
    """dl_op/da0 by the implicit-function theorem vs central differences of settled
    equilibria (h = 1e-3, truncation ~h^2 l''' ~ 1e-7 m per unit a0); measured agreement
    ~1e-6 relative."""
    eq = pilot.equations()
    a0 = np.linspace(0.02, 0.2, len(pilot.muscles))
    op = operating_point(pilot, eq.param_vector({"a0": a0}))
    S = equilibrium_sensitivity(eq, op.x, op.p, "a0")
    k, h = 13, 1e-3
    dl = np.array([op.x[eq.state_slices[mu["PE"].name]] / op.l_op[i]
                   @ S[eq.state_slices[mu["PE"].name], k] for i, mu in enumerate(pilot.muscles)])
    e = np.zeros(len(a0))
    e[k] = h
    lp = operating_point(pilot, eq.param_vector({"a0": a0 + e}), op.x).l_op
    lm = operating_point(pilot, eq.param_vector({"a0": a0 - e}), op.x).l_op
    fd = (lp - lm) / (2 * h)
    assert np.max(np.abs(fd)) > 1e-3                       # a0 moves the posture
    assert np.max(np.abs(dl - fd)) < 1e-3 * np.max(np.abs(fd))
