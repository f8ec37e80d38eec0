"""Causality beyond the easy case: derivative causality (dependent storages, mass-matrix
form), a planar double pendulum from the mechanics layer against Lagrange's equations
(sympy.physics.mechanics), the singular-perturbation rewrite converging to the rigid
model, and algebraic loops (linear: solved symbolically; nonlinear: a DAE)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from pilotbdft.bondgraph import (C, I, One, R, Se, Sf, Model, Zero, generate, listing,
                                 simulate)
from pilotbdft.bondgraph.operations import soften
from pilotbdft.mechanics import Ground, RigidBody, spherical_joint
from pilotbdft.mechanics.joints import SoftConstraint

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference.lagrange import double_pendulum  # noqa: E402

# --------------------------------------------------------------------------- derivative


def test_two_rigidly_coupled_inertias_act_as_their_sum():
    F, b, m1, m2 = 2.0, 0.6, 1.5, 0.5
    m = Model("coupled")
    j = m.add(One("v"))
    m.bond(m.add(Se("F", F)), j)
    m.bond(j, m.add(R("b", b)))
    m.bond(j, m.add(I("m1", m1)))
    m.bond(j, m.add(I("m2", m2)))
    eq = generate(m)
    assert [el.name for el in eq.causality.derivative] == ["m2"]
    assert "'m2'" in eq.causality.describe() and "derivative" in eq.causality.describe()
    assert "m2" in listing(eq).split("derivative causality:")[1]
    assert eq.state_names == ["m1"]
    t = np.linspace(0.0, 10.0, 201)
    ds = simulate(eq, t_grid=t, outputs=["*"], rtol=1e-11, atol=1e-13)
    v = F / b * (1 - np.exp(-b * t / (m1 + m2)))          # (m1 + m2) v' = F - b v
    np.testing.assert_allclose(ds["m1.p"].values, m1 * v, atol=1e-9)
    np.testing.assert_allclose(ds["b1.f"].values, v, atol=1e-9)
    np.testing.assert_allclose(ds["m2.energy"].values, 0.5 * m2 * v ** 2, atol=1e-9)
    # the dependent inertia takes its share of the force: e = m2 v'
    vdot = F / (m1 + m2) * np.exp(-b * t / (m1 + m2))
    m2_bond = eq.model.element("m2").p.bond
    np.testing.assert_allclose(ds[f"{m2_bond.name}.e"].values, m2 * vdot, atol=1e-9)


def test_two_parallel_capacitors_act_as_their_sum():
    I0, Rv, c1, c2 = 0.3, 4.0, 0.2, 0.6
    m = Model("caps")
    n = m.add(Zero("u"))
    m.bond(m.add(Sf("I0", I0)), n)
    m.bond(n, m.add(C("C1", 1 / c1)))
    m.bond(n, m.add(C("C2", 1 / c2)))
    m.bond(n, m.add(R("R", Rv)))
    eq = generate(m)
    assert [el.name for el in eq.causality.derivative] == ["C2"]
    t = np.linspace(0.0, 12.0, 121)
    ds = simulate(eq, t_grid=t, outputs=["*"], rtol=1e-11, atol=1e-13)
    u = I0 * Rv * (1 - np.exp(-t / (Rv * (c1 + c2))))
    np.testing.assert_allclose(ds["C1.q"].values, c1 * u, atol=1e-10)
    np.testing.assert_allclose(ds["C2.energy"].values, 0.5 * c2 * u ** 2, atol=1e-10)


# --------------------------------------------------------------------------- double pendulum

G = np.array([0.0, -9.81, 0.0])
L1, L2, MA, MB = 1.0, 0.8, 1.0, 0.7
TH0 = (0.6, -0.3)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def planar_double_pendulum(soft=None):
    """Two rigid links joined by spherical joints, gravity along -y; body frames have the
    origin at the proximal joint and the link along -y, so the motion stays planar."""
    J1 = np.diag([0.02, 0.01, MA * L1 ** 2 / 12])
    J2 = np.diag([0.02, 0.01, MB * L2 ** 2 / 12])
    m = Model("dp")
    ground = Ground(m)
    R1, R2 = _rz(TH0[0]), _rz(TH0[1])
    b1 = RigidBody(m, "b1", MA, J1, com=(0, -L1 / 2, 0), R0=R1, origin0=(0, 0, 0), gravity=G)
    b2 = RigidBody(m, "b2", MB, J2, com=(0, -L2 / 2, 0), R0=R2,
                   origin0=R1 @ np.array([0, -L1, 0]), gravity=G)
    spherical_joint(m, "j1", ground, b1, (0, 0, 0), (0, 0, 0))
    spherical_joint(m, "j2", b1, b2, (0, -L1, 0), (0, 0, 0), soft=soft)
    return m


def link_angles(ds):
    """Absolute link angles about z from the attitude quaternions (w, x, y, z)."""
    out = []
    for b in ("b1", "b2"):
        q = ds[f"state:{b}.attitude"].values
        out.append(np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0])))
    return np.array(out)


@pytest.fixture(scope="module")
def pendulum_reference():
    t = np.linspace(0.0, 5.0, 501)
    return t, double_pendulum(t, TH0, m=(MA, MB), L=(L1, L2), g=9.81)


@pytest.fixture(scope="module")
def rigid_pendulum(pendulum_reference):
    t, _ = pendulum_reference
    eq = generate(planar_double_pendulum())
    ds = simulate(eq, t_grid=t, outputs=["*.energy"], rtol=1e-10, atol=1e-12)
    return eq, ds


def test_double_pendulum_matches_lagrange(pendulum_reference, rigid_pendulum):
    t, ref = pendulum_reference
    eq, ds = rigid_pendulum
    # the rigid joints put both translational inertias in derivative causality
    assert sorted(el.name for el in eq.causality.derivative) == ["b1.m", "b2.m"]
    assert eq.implicit.method.startswith("linear")
    ang = link_angles(ds)
    for k in range(2):
        err = np.max(np.abs(ang[k] - ref[k])) / np.max(np.abs(ref[k]))
        assert err < 1e-6, (k, err)
    # and the motion is not trivial: the second link swings through large angles
    assert np.ptp(ref[1]) > 0.5


def test_double_pendulum_conserves_energy(rigid_pendulum):
    eq, ds = rigid_pendulum
    T = sum(ds[k].values for k in ds.data_vars if k.endswith(".energy"))
    y1 = ds["state:b1.position"].values[:, 1]
    y2 = ds["state:b2.position"].values[:, 1]
    E = T + 9.81 * (MA * y1 + MB * y2)
    assert np.ptp(E) < 1e-6 * np.max(np.abs(T))


def test_softened_joint_converges_to_rigid(pendulum_reference):
    """Singular perturbation: joint 2 as a stiff spring-damper (k, c ~ sqrt(k)); the
    error against the rigid (Lagrange) solution falls monotonically as k grows."""
    t, ref = pendulum_reference
    errors = []
    for k in (1e3, 1e4, 1e5, 1e6):
        eq = generate(planar_double_pendulum(soft=SoftConstraint(k, np.sqrt(k))))
        assert [el.name for el in eq.causality.derivative] == ["b1.m"]  # b2.m now integral
        ds = simulate(eq, t_grid=t, rtol=1e-9, atol=1e-11, outputs=["j2.soft.C.energy"])
        errors.append(np.max(np.abs(link_angles(ds) - ref[:2])))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 5e-3, errors


def test_soften_two_masses_converges_to_summed_inertia():
    """operations.soften on a rigid bond between two mass junctions: with the bond rigid
    the second mass is dependent; softened, the masses oscillate against each other with
    an amplitude ~ F/k that vanishes as k grows."""
    F, b, m1, m2 = 2.0, 0.6, 1.5, 0.5

    def build():
        m = Model("pair")
        j1, j2 = m.add(One("v1")), m.add(One("v2"))
        m.bond(m.add(Se("F", F)), j1)
        m.bond(j1, m.add(R("b", b)))
        m.bond(j1, m.add(I("m1", m1)))
        m.bond(j2, m.add(I("m2", m2)))
        link = m.bond(j1, j2, name="link")
        return m, link

    t = np.linspace(0.0, 5.0, 251)
    v = F / b * (1 - np.exp(-b * t / (m1 + m2)))
    m, _ = build()
    assert [el.name for el in generate(m).causality.derivative] == ["m2"]
    errors = []
    for k in (1e2, 1e3, 1e4, 1e5):
        m, link = build()
        c_el, r_el = soften(m, link, k, 0.5 * np.sqrt(k), name="spring")
        assert c_el.name == "spring.C" and r_el.name == "spring.R"
        eq = generate(m)
        assert not eq.causality.derivative
        ds = simulate(eq, t_grid=t, rtol=1e-10, atol=1e-12, outputs=["m2.p"])
        errors.append(np.max(np.abs(ds["m2.p"].values / m2 - v)))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-3


# --------------------------------------------------------------------------- algebraic loops


def loop_circuit(r1=None):
    """E -- R1 -- C in series with (R2 || R3). R1, R2, R3 all indifferent: SCAP must tear."""
    m = Model("loop")
    j = m.add(One("i"))
    node = m.add(Zero("node"))
    m.bond(m.add(Se("E", 10.0)), j)
    m.bond(j, m.add(R("R1", 2.0) if r1 is None else R("R1", effort=r1)))
    m.bond(j, m.add(C("Cap", 1 / 0.5)))        # capacitance 0.5
    m.bond(j, node)
    m.bond(node, m.add(R("R2", 3.0)))
    m.bond(node, m.add(R("R3", 6.0)))
    return m


def test_linear_algebraic_loop_is_torn_and_solved():
    eq = generate(loop_circuit())
    assert eq.implicit.tears, "expected a torn loop"
    assert eq.implicit.method == "linear loop solved"
    assert not eq.is_dae
    assert "torn" in listing(eq)
    # hand solution: i = (E - q/Cap) / (R1 + R2 R3 / (R2 + R3)), Rtot = 2 + 2 = 4
    E, Cap, Rtot, Rp = 10.0, 0.5, 4.0, 2.0
    t = np.linspace(0.0, 10.0, 201)
    ds = simulate(eq, t_grid=t, outputs=["*"], rtol=1e-11, atol=1e-13)
    q = Cap * E * (1 - np.exp(-t / (Rtot * Cap)))
    i = E / Rtot * np.exp(-t / (Rtot * Cap))
    np.testing.assert_allclose(ds["Cap.q"].values, q, atol=1e-9)
    bonds = {b.head.element.name: b.name for b in eq.model.bonds}
    np.testing.assert_allclose(ds[f"{bonds['R1']}.f"].values, i, atol=1e-9)
    np.testing.assert_allclose(ds[f"{bonds['R2']}.f"].values, i * Rp / 3.0, atol=1e-9)
    np.testing.assert_allclose(ds[f"{bonds['R3']}.e"].values, i * Rp, atol=1e-9)


def test_nonlinear_algebraic_loop_becomes_a_dae():
    law = lambda f, s: 2.0 * f + 0.5 * f ** 3    # noqa: E731  (needs flow in)
    eq = generate(loop_circuit(r1=law))
    assert eq.is_dae and eq.implicit.tears
    t = np.linspace(0.0, 4.0, 81)
    ds = simulate(eq, t_grid=t, outputs=["*.f", "Cap.q"], rtol=1e-10, atol=1e-12)
    E, Cap, Rp = 10.0, 0.5, 2.0

    def current(q):       # E - q/Cap = R1(i) + Rp i, monotone in i
        return brentq(lambda i: E - q / Cap - (2.0 * i + 0.5 * i ** 3) - Rp * i, -50, 50,
                      xtol=1e-14)
    ref = solve_ivp(lambda tt, q: [current(q[0])], (0, 4.0), [0.0], t_eval=t, rtol=1e-11,
                    atol=1e-13)
    np.testing.assert_allclose(ds["Cap.q"].values, ref.y[0], atol=1e-7)
    i_ref = np.array([current(q) for q in ref.y[0]])
    bonds = {b.head.element.name: b.name for b in eq.model.bonds}
    np.testing.assert_allclose(ds[f"{bonds['R1']}.f"].values, i_ref, atol=1e-6)
