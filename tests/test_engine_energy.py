"""Energy: conservation in conservative nonlinear graphs, and the power balance
d(stored energy)/dt = source power - dissipated power read from the graph's own bond
powers and storage energies."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, trapezoid
from scipy.special import ellipk

from pilotbdft.bondgraph import (C, GY, I, MSe, One, R, Sf, TF, Model, Zero, generate,
                                 simulate)


def power_into(ds, bond, element_name):
    """Power flowing into the named element through `bond` (half-arrow convention)."""
    p = ds[f"{bond.name}.power"].values
    return p if bond.head.element.name == element_name else -p


def one_port_bonds(model, kinds):
    return [(el, el.p.bond) for el in model.elements.values() if el.kind in kinds]


# --------------------------------------------------------------------------- conservative


def test_duffing_oscillator_conserves_energy():
    k, k3, mass = 4.0, 25.0, 0.5
    m = Model("duffing")
    j = m.add(One("v"))
    m.bond(j, m.add(I("m", mass, init=0.3)))
    m.bond(j, m.add(C("spring", effort=lambda q, s: k * q + k3 * q ** 3,
                      energy=lambda q, s: k * q ** 2 / 2 + k3 * q ** 4 / 4, init=0.4)))
    eq = generate(m)
    ds = simulate(eq, 20.0, n_out=2001, rtol=1e-11, atol=1e-13)
    E = ds["m.energy"].values + ds["spring.energy"].values
    E0 = 0.3 ** 2 / (2 * mass) + k * 0.4 ** 2 / 2 + k3 * 0.4 ** 4 / 4   # by hand
    assert abs(E[0] - E0) < 1e-14
    assert np.max(np.abs(E - E0)) < 1e-8 * E0
    # it really is nonlinear: the spring force at 0.4 is far from the linear part
    assert k3 * 0.4 ** 3 > k * 0.4


@pytest.mark.parametrize("theta0", [0.3, 2.5])
def test_pendulum_period_and_energy(theta0):
    """Pendulum as I (inertia about the pivot) + C with e = m g l sin(theta): the period is
    4 K(sin^2(theta0/2)) / w0 (complete elliptic integral), energy is constant."""
    mass, l, g = 1.3, 0.7, 9.81
    Jp = mass * l ** 2
    m = Model("pendulum")
    j = m.add(One("theta_dot"))
    m.bond(j, m.add(I("J", Jp)))
    m.bond(j, m.add(C("gravity", init=theta0, effort=lambda q, s: mass * g * l * ca.sin(q),
                      energy=lambda q, s: mass * g * l * (1 - ca.cos(q)))))
    eq = generate(m)
    w0 = np.sqrt(g / l)
    T = 4 * ellipk(np.sin(theta0 / 2) ** 2) / w0
    t = np.concatenate([np.linspace(0, T, 401), [1.25 * T]])
    ds = simulate(eq, t_grid=t, rtol=1e-12, atol=1e-14, outputs=["*.energy", "gravity.q"])
    th = ds["gravity.q"].values
    assert abs(th[100]) < 1e-7              # t = T/4: through the bottom
    assert abs(th[200] + theta0) < 1e-7     # t = T/2: other extreme
    assert abs(th[400] - theta0) < 1e-7     # t = T: back
    E = ds["J.energy"].values + ds["gravity.energy"].values
    E0 = mass * g * l * (1 - np.cos(theta0))
    assert np.max(np.abs(E - E0)) < 1e-9 * E0


# --------------------------------------------------------------------------- power balance


def motor_drive():
    """Voltage-driven DC motor (GY), gear (TF), compliant shaft (nonlinear C) into a
    damped load, a flow source stirring the shaft node, nonlinear rotor friction."""
    m = Model("drive")
    Kt, ratio = 0.8, 3.0
    u = m.add(MSe("u", lambda s: 5.0 * ca.sin(3.0 * s.t) + 1.0))
    ie = m.add(One("i"))
    m.bond(u, ie)
    m.bond(ie, m.add(R("Ra", 1.2)))
    m.bond(ie, m.add(I("La", 0.05)))
    gy = m.add(GY("motor", Kt))
    m.bond(ie, gy.port("p1"))
    w = m.add(One("w"))
    m.bond(gy.port("p2"), w)
    m.bond(w, m.add(I("rotor", 0.02, init=0.1)))
    m.bond(w, m.add(R("friction", effort=lambda f, s: 0.05 * f + 0.01 * f ** 3)))
    tf = m.add(TF("gear", 1.0 / ratio))
    m.bond(w, tf.port("p1"))
    node = m.add(Zero("shaft"))
    m.bond(tf.port("p2"), node)
    m.bond(node, m.add(C("compliance", init=0.02, effort=lambda q, s: 40.0 * q + 300.0 * q ** 3,
                         energy=lambda q, s: 20.0 * q ** 2 + 75.0 * q ** 4)))
    m.bond(m.add(Sf("stir", lambda s: 0.2 * ca.cos(1.7 * s.t))), node)
    load = m.add(One("load"))
    m.bond(node, load)
    m.bond(load, m.add(I("inertia", 0.5)))
    m.bond(load, m.add(R("drag", 0.3)))
    return m


def test_power_balance_from_bond_powers():
    model = motor_drive()
    eq = generate(model)
    assert not eq.causality.derivative
    t = np.linspace(0.0, 4.0, 8001)
    ds = simulate(eq, t_grid=t, outputs=["*"], rtol=1e-11, atol=1e-13)
    storages = [el for el in model.elements.values() if el.kind in ("C", "I")]
    E = sum(ds[f"{el.name}.energy"].values for el in storages)
    P_src = sum(-power_into(ds, b, el.name) for el, b in one_port_bonds(model, ("MSe", "Sf")))
    P_dis = sum(power_into(ds, b, el.name) for el, b in one_port_bonds(model, ("R",)))
    # dissipation is non-negative for these laws
    assert np.all(P_dis > -1e-12)
    # integral form: E(t) - E(0) = int (P_src - P_dis) dt  (trapezoid, h = 5e-4); the
    # scale is the energy that went through the system (a sign error on any bond is O(1))
    W = cumulative_trapezoid(P_src - P_dis, t, initial=0.0)
    scale = trapezoid(np.abs(P_src) + P_dis, t)
    assert scale > 5.0
    assert np.max(np.abs(E - E[0] - W)) < 1e-5 * scale
    # storage energies agree with the power entering the storages
    P_store = sum(power_into(ds, el.p.bond, el.name) for el in storages)
    np.testing.assert_allclose(cumulative_trapezoid(P_store, t, initial=0.0), E - E[0],
                               atol=1e-5 * scale)


def test_power_balance_pointwise():
    """At every output time: d/dt sum(E) (chain rule through the states' rates) equals
    source power minus dissipated power; junctions, TF and GY store and lose nothing."""
    model = motor_drive()
    eq = generate(model)
    storages = [el for el in model.elements.values() if el.kind in ("C", "I")]
    E = sum(eq.outputs[f"{el.name}.energy"] for el in storages)
    dEdt = ca.mtimes(ca.jacobian(E, eq.x), eq.xdot)
    f = ca.Function("dE", [eq.t, eq.x, eq.u, eq.p], [dEdt])
    t = np.linspace(0.0, 3.0, 61)
    ds = simulate(eq, t_grid=t, outputs=["*.power"], rtol=1e-9, atol=1e-11)
    X = np.column_stack([ds[f"state:{n}"].values for n in eq.state_names])
    lhs = np.array([float(f(tt, xx, [], [])) for tt, xx in zip(t, X)])
    P_src = sum(-power_into(ds, b, el.name) for el, b in one_port_bonds(model, ("MSe", "Sf")))
    P_dis = sum(power_into(ds, b, el.name) for el, b in one_port_bonds(model, ("R",)))
    np.testing.assert_allclose(lhs, P_src - P_dis, atol=1e-10 * np.max(np.abs(lhs)))


def test_power_balance_scipy_path_agrees():
    model = motor_drive()
    eq = generate(model)
    t = np.linspace(0.0, 2.0, 101)
    a = simulate(eq, t_grid=t, outputs=["*.energy"], rtol=1e-10, atol=1e-12)
    b = simulate(eq, t_grid=t, outputs=["*.energy"], method="scipy", rtol=1e-10, atol=1e-12)
    for k in a.data_vars:
        np.testing.assert_allclose(a[k].values, b[k].values, atol=1e-6)
