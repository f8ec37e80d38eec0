"""Linear bond graphs against closed-form solutions.

Each model is built from engine elements and compared with the textbook solution of the
ODE it stands for (written here independently of the engine): series RLC and
mass-spring-damper step responses (CVODES and the scipy cross-check path), a 2-DOF
undamped oscillator (eigenfrequencies of the linearised generated equations vs. the
roots of det(K - w^2 M) = 0, and the simulated trajectory vs. the modal solution), and a
3-D point mass on an anisotropic 3-D spring (multibond of size 3)."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pilotbdft.bondgraph import C, I, One, R, Se, Model, Zero, generate, simulate


def second_order_response(t, w0, zeta, xs, x0, v0):
    """x'' + 2 zeta w0 x' + w0^2 (x - xs) = 0, x(0)=x0, x'(0)=v0 (zeta != 1).
    Returns x(t), x'(t) from the characteristic roots (complex when underdamped)."""
    d = np.sqrt(complex(zeta ** 2 - 1.0))
    s1, s2 = w0 * (-zeta + d), w0 * (-zeta - d)
    y0 = x0 - xs
    A = (v0 - s2 * y0) / (s1 - s2)
    B = y0 - A
    x = xs + A * np.exp(s1 * t) + B * np.exp(s2 * t)
    v = A * s1 * np.exp(s1 * t) + B * s2 * np.exp(s2 * t)
    return x.real, v.real


def series_rlc(L, Rv, Cap, E):
    m = Model("rlc")
    j = m.add(One("i"))
    m.bond(m.add(Se("E", E)), j)
    m.bond(j, m.add(I("L", L)))
    m.bond(j, m.add(R("R", Rv)))
    m.bond(j, m.add(C("C", 1.0 / Cap)))          # stiffness = 1/capacitance
    return m


@pytest.mark.parametrize("method", ["cvodes", "scipy"])
@pytest.mark.parametrize("Rv", [0.5, 7.0])     # under- and overdamped
def test_series_rlc_step_response(method, Rv):
    L, Cap, E = 0.5, 0.2, 3.0
    eq = generate(series_rlc(L, Rv, Cap, E))
    t = np.linspace(0.0, 6.0, 301)
    ds = simulate(eq, t_grid=t, method=method, rtol=1e-10, atol=1e-12,
                  outputs=["C.q", "L.p", "*.f"])
    w0 = 1.0 / np.sqrt(L * Cap)
    zeta = Rv / 2.0 * np.sqrt(Cap / L)
    q, i = second_order_response(t, w0, zeta, xs=Cap * E, x0=0.0, v0=0.0)
    tol = 1e-7 if method == "cvodes" else 1e-5
    assert np.max(np.abs(ds["C.q"].values - q)) < tol * Cap * E
    assert np.max(np.abs(ds["L.p"].values - L * i)) < tol * Cap * E * w0 * L
    # a 1-junction: every bond carries the loop current
    for b in eq.model.bonds:
        np.testing.assert_allclose(ds[f"{b.name}.f"].values, i, atol=10 * tol * Cap * E * w0)


def mass_spring_damper(m_, k, c, F, x0):
    m = Model("msd")
    kp = m.param("k", k, "N/m")
    j = m.add(One("v"))
    m.bond(m.add(Se("F", F)), j)
    m.bond(j, m.add(I("mass", m_)))
    m.bond(j, m.add(C("spring", kp, init=x0)))
    m.bond(j, m.add(R("damper", c)))
    return m


@pytest.mark.parametrize("method", ["cvodes", "scipy"])
def test_mass_spring_damper_step_and_initial_displacement(method):
    m_, k, c, F, x0 = 2.0, 50.0, 1.5, 4.0, -0.1
    eq = generate(mass_spring_damper(m_, k, c, F, x0))
    t = np.linspace(0.0, 8.0, 401)
    for kk in (k, 2 * k):   # also a parameter override at simulation time
        ds = simulate(eq, t_grid=t, method=method, params={"k": kk}, rtol=1e-10, atol=1e-12,
                      outputs=["spring.q", "mass.p"])
        w0 = np.sqrt(kk / m_)
        x, v = second_order_response(t, w0, c / (2 * np.sqrt(kk * m_)), F / kk, x0, 0.0)
        tol = 1e-7 if method == "cvodes" else 2e-5
        assert np.max(np.abs(ds["spring.q"].values - x)) < tol
        assert np.max(np.abs(ds["mass.p"].values - m_ * v)) < tol * m_ * w0
        # the state variables in the dataset are the same numbers
        np.testing.assert_allclose(ds["state:spring"].values[:, 0], ds["spring.q"].values)


# --------------------------------------------------------------------------- 2-DOF

M1, M2, K1, K2, K3 = 1.0, 2.5, 30.0, 12.0, 20.0


def two_dof(x10=0.0, x20=0.0):
    """wall -k1- m1 -k2- m2 -k3- wall. Spring states: q1 = x1, q2 = x1 - x2, q3 = x2."""
    m = Model("2dof")
    v1, v2 = m.add(One("v1")), m.add(One("v2"))
    m.bond(v1, m.add(I("m1", M1)))
    m.bond(v2, m.add(I("m2", M2)))
    m.bond(v1, m.add(C("k1", K1, init=x10)))
    mid = m.add(Zero("F12"))
    m.bond(v1, mid)
    m.bond(mid, v2)
    m.bond(mid, m.add(C("k2", K2, init=x10 - x20)))
    m.bond(v2, m.add(C("k3", K3, init=x20)))
    return m


def analytic_2dof_frequencies():
    # det(K - w^2 M) = 0  ->  M1 M2 w^4 - (M1 (k2+k3) + M2 (k1+k2)) w^2 + det K = 0
    a = M1 * M2
    b = -(M1 * (K2 + K3) + M2 * (K1 + K2))
    c = (K1 + K2) * (K2 + K3) - K2 ** 2
    disc = np.sqrt(b * b - 4 * a * c)
    return np.sqrt(np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)]))


def test_two_dof_eigenfrequencies_from_linearised_equations():
    eq = generate(two_dof())
    A = ca.Function("A", [eq.x, eq.p], [ca.jacobian(eq.xdot, eq.x)])(eq.x0, eq.p_default)
    lam = np.linalg.eigvals(np.array(A))
    # 5 states (3 springs, 2 masses) for 2 DOF: +-i w1, +-i w2 and one zero eigenvalue
    # (the spring deflections obey q2 = q1 - q3)
    assert np.all(np.abs(lam.real) < 1e-9)
    w = np.sort(lam.imag[lam.imag > 1e-6])
    np.testing.assert_allclose(w, analytic_2dof_frequencies(), rtol=1e-10)
    assert np.sum(np.abs(lam) < 1e-9) == 1


def test_two_dof_trajectory_against_modal_solution():
    x10, x20 = 0.05, -0.02
    eq = generate(two_dof(x10, x20))
    t = np.linspace(0.0, 5.0, 501)
    ds = simulate(eq, t_grid=t, rtol=1e-11, atol=1e-13, outputs=["k1.q", "k3.q", "m1.p", "m2.p"])
    Mm = np.diag([M1, M2])
    Km = np.array([[K1 + K2, -K2], [-K2, K2 + K3]])
    w = analytic_2dof_frequencies()
    x0 = np.array([x10, x20])
    x = np.zeros((2, t.size))
    v = np.zeros((2, t.size))
    for wi in w:
        # mode shape from the first row of (K - w^2 M) phi = 0
        phi = np.array([Km[0, 1], -(Km[0, 0] - wi ** 2 * M1)])
        a = phi @ Mm @ x0 / (phi @ Mm @ phi)
        x += a * np.outer(phi, np.cos(wi * t))
        v += -a * wi * np.outer(phi, np.sin(wi * t))
    np.testing.assert_allclose(ds["k1.q"].values, x[0], atol=1e-8)
    np.testing.assert_allclose(ds["k3.q"].values, x[1], atol=1e-8)
    np.testing.assert_allclose(ds["m1.p"].values, M1 * v[0], atol=1e-7)
    np.testing.assert_allclose(ds["m2.p"].values, M2 * v[1], atol=1e-7)


# --------------------------------------------------------------------------- multibond


def _rotation(a, b, c):
    def rx(t):
        return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])

    def rz(t):
        return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    return rz(a) @ rx(b) @ rz(c)


@pytest.mark.parametrize("rotated", [False, True])
def test_multibond_point_mass_on_anisotropic_spring(rotated):
    """m x'' = -K x with K = Q diag(k) Q^T: each principal axis oscillates on its own."""
    mass, k = 0.8, np.array([5.0, 20.0, 45.0])
    Q = _rotation(0.4, -0.7, 1.1) if rotated else np.eye(3)
    K = Q @ np.diag(k) @ Q.T
    x0 = np.array([0.1, -0.2, 0.05])
    m = Model("mass3d")
    j = m.add(One("v", 3))
    m.bond(j, m.add(I("m", mass, size=3)))
    m.bond(j, m.add(C("spring", K, size=3, init=x0)))
    eq = generate(m)
    assert eq.nx == 2 * 3      # one state per component of the I's momentum and the C's displacement
    t = np.linspace(0.0, 4.0, 201)
    ds = simulate(eq, t_grid=t, rtol=1e-11, atol=1e-13, outputs=["spring.q", "m.p", "spring.energy"])
    X = ds["spring.q"].values                  # (time, 3)
    P = ds["m.p"].values
    w = np.sqrt(k / mass)
    xi0 = Q.T @ x0                             # principal coordinates
    xi = xi0[None, :] * np.cos(np.outer(t, w))
    vi = -xi0[None, :] * w[None, :] * np.sin(np.outer(t, w))
    np.testing.assert_allclose(X @ Q, xi, atol=1e-8)
    np.testing.assert_allclose(P @ Q / mass, vi, atol=1e-7)
    E0 = 0.5 * x0 @ K @ x0
    np.testing.assert_allclose(ds["spring.energy"].values + np.sum(P ** 2, 1) / (2 * mass), E0,
                               rtol=1e-8)
