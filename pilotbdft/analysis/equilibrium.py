"""Static equilibrium of the pilot model on its configuration manifold.

`static_equilibrium` solves f(x(z, p), p) = 0 for the 7 configuration coordinates z
(`pilot.configuration.state_map`) by damped Gauss-Newton, started from a given z or from
the end of a free response from the initial pose (as the sweeps start). The CasADi
functions are built once per model and kept on it.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..pilot.configuration import CONFIG_SIZE, configuration_of, state_map
from .compiled import free_integrator

__all__ = ["static_equilibrium", "free_equilibrium"]


def _cache(pm):
    return pm.__dict__.setdefault("_equilibrium_cache", {})


def free_equilibrium(pm, pvec, t_settle=8.0, tol=1e-6, max_rounds=4):
    """End state of a free response from the initial pose, in rounds of t_settle seconds
    until the largest state rate is below tol (as analysis.bdft.equilibrium; the
    integrator is compiled once per model)."""
    eq, cache = pm.equations(), _cache(pm)
    if "free" not in cache:
        cache["free"] = (free_integrator(eq, np.array([0.0, t_settle])), eq.function(),
                         eq.state_vector(pm.initial_state(0.0)))
    F, rate_fn, x = cache["free"]
    for _ in range(max_rounds):
        x = np.array(F(x0=x, p=pvec)["xf"]).ravel()
        if np.max(np.abs(np.array(rate_fn(0.0, x, np.zeros(eq.u.numel()), pvec)))) < tol:
            break
    return x


def _balance(pm):
    """x(z, p), the state rates f(x(z, p), p), and those with their Jacobian in z, as
    CasADi functions built once per model."""
    cache = _cache(pm)
    if "balance" not in cache:
        eq = pm.equations()
        X = state_map(pm)
        z = ca.SX.sym("z", CONFIG_SIZE)
        rates = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.SX.zeros(1 + eq.u.numel()))
        F = ca.substitute(rates, eq.x, X(z, eq.p))
        cache["balance"] = (X, ca.Function("rates", [z, eq.p], [F]),
                            ca.Function("balance", [z, eq.p], [F, ca.jacobian(F, z)]))
    return cache["balance"]


def static_equilibrium(pm, pvec, z0=None, tol=1e-10, max_iter=40):
    """z with f(x(z, p), p) = 0 by damped Gauss-Newton from z0 (default: the configuration
    of the free-response equilibrium from the initial pose, the sweeps' starting point),
    until the largest state rate is below tol; returns (z, x, largest state rate left).
    A caller should check the rate: from a poor start the search can stall."""
    X, rates, fun = _balance(pm)
    if z0 is None:
        z0 = configuration_of(pm, free_equilibrium(pm, pvec))
    zk = np.array(z0, float)
    size = lambda zz: float(np.linalg.norm(np.array(rates(zz, pvec))))
    for _ in range(max_iter):
        r, J = (np.array(v) for v in fun(zk, pvec))
        if np.max(np.abs(r)) < tol:
            break
        step = np.linalg.lstsq(J, -r.ravel(), rcond=None)[0]
        r0, t = np.linalg.norm(r), 1.0
        while t > 1e-4 and not size(zk + t * step) < r0:   # backtrack (also from NaN)
            t *= 0.5
        if t <= 1e-4:
            break
        zk = zk + t * step
    r = np.array(rates(zk, pvec)).ravel()
    return zk, np.array(X(zk, pvec)).ravel(), float(np.max(np.abs(r)))
