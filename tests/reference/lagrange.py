"""Planar double pendulum from Lagrange's equations with sympy.physics.mechanics.

Independent of the bond-graph engine: absolute angles th1, th2 of two links hanging
from a fixed pivot (angle 0 = hanging down along -y, positive counter-clockwise about z).
Link i: mass m_i, length L_i (joint to joint), COM at L_i/2, inertia Izz_i about its COM.
"""
from functools import lru_cache

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me
from scipy.integrate import solve_ivp


@lru_cache(maxsize=4)
def _equations():
    th1, th2 = me.dynamicsymbols("th1 th2")
    w1, w2 = me.dynamicsymbols("w1 w2")
    m1, m2, L1, L2, I1, I2, g = sp.symbols("m1 m2 L1 L2 I1 I2 g")
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", [th1, N.z])
    B = N.orientnew("B", "Axis", [th2, N.z])
    A.set_ang_vel(N, w1 * N.z)
    B.set_ang_vel(N, w2 * N.z)
    O = me.Point("O")
    O.set_vel(N, 0)
    G1 = O.locatenew("G1", -L1 / 2 * A.y)
    E = O.locatenew("E", -L1 * A.y)
    G2 = E.locatenew("G2", -L2 / 2 * B.y)
    for P in (G1, E, G2):
        P.set_vel(N, P.pos_from(O).dt(N).subs({th1.diff(): w1, th2.diff(): w2}))
    bA = me.RigidBody("A", G1, A, m1, (me.inertia(A, 0, 0, I1), G1))
    bB = me.RigidBody("B", G2, B, m2, (me.inertia(B, 0, 0, I2), G2))
    loads = [(G1, -m1 * g * N.y), (G2, -m2 * g * N.y)]
    km = me.KanesMethod(N, q_ind=[th1, th2], u_ind=[w1, w2],
                        kd_eqs=[th1.diff() - w1, th2.diff() - w2])
    km.kanes_equations([bA, bB], loads)
    M = km.mass_matrix_full
    F = km.forcing_full
    args = (th1, th2, w1, w2, m1, m2, L1, L2, I1, I2, g)
    return sp.lambdify(args, M, "numpy"), sp.lambdify(args, F, "numpy")


def double_pendulum(t_eval, th0, m=(1.0, 0.7), L=(1.0, 0.8), Izz=None, g=9.81,
                    rtol=1e-12, atol=1e-12):
    """Angles (th1, th2) and rates at t_eval from initial angles th0, zero rates."""
    Izz = Izz or (m[0] * L[0] ** 2 / 12, m[1] * L[1] ** 2 / 12)
    Mf, Ff = _equations()
    pars = (m[0], m[1], L[0], L[1], Izz[0], Izz[1], g)

    def rhs(t, y):
        return np.linalg.solve(Mf(*y, *pars), Ff(*y, *pars)).ravel()

    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), [th0[0], th0[1], 0, 0], t_eval=t_eval,
                    method="DOP853", rtol=rtol, atol=atol)
    return sol.y
