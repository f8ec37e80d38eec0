"""Static equilibrium, in one place: by a free response, and on the configuration manifold.

`settle` lets the model come to rest: a free response (no excitation) in rounds of
`t_settle` seconds until the largest state rate is below `tol`. It works for every model
(pilot, bare stick, activation dynamics) and is how the sweeps start.

`static_equilibrium` solves f(x(z, p), p) = 0 for the 7 configuration coordinates z of the
pilot (`pilot.configuration.state_map`) by damped Gauss-Newton (Levenberg-Marquardt when
Gauss-Newton crawls from a far start), from a given z or from the end of a free response
from the initial pose. On the manifold the integrated geometric
states are exactly consistent, so the solution is unique, converges to round-off in a few
steps, and the implicit-function theorem on the 7 x 7 force balance gives dz/dp
(`configuration_sensitivity`).

Every CasADi function is built once per model (kept on the model), not per call.
"""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from pilotbdft.pilot.configuration import CONFIG_SIZE, configuration_of, state_map
from pilotbdft.analysis import interrupt
from pilotbdft.analysis.compiled import free_integrator
from pilotbdft.analysis.solver_errors import (SolverError, solver_call as _solver_call)   # named failures, Ctrl-C honoured

__all__ = ["EQUILIBRIUM_STEPS", "settle", "settle_tools", "static_equilibrium", "free_equilibrium",
           "configuration_sensitivity", "on_manifold"]

EQUILIBRIUM_STEPS = 20000   # per settling round; the default pilot needs about 540


def _cache(obj) -> dict:
    """Functions built for a model, kept on the model's own object (freed with it)."""
    from pilotbdft.bondgraph.memo import memo
    return memo(obj, "equilibrium", dict)


def settle_tools(eq, t_settle=8.0, max_steps=EQUILIBRIUM_STEPS):
    """(integrator over one settling round, rates at rest, the integrator's lock) of
    `settle`, built once per model and kept on it."""
    cache, key = _cache(eq), ("settle", float(t_settle), int(max_steps))
    if key not in cache:
        u = ca.SX.zeros(eq.u.numel())
        rates = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.vertcat(ca.SX(0), u))
        cache[key] = (free_integrator(eq, np.array([0.0, t_settle]), max_num_steps=max_steps),
                      ca.Function("rates", [eq.x, eq.p], [rates]), threading.Lock())
    return cache[key]


def settle(eq, pvec, x0, t_settle=8.0, tol=1e-6, max_rounds=4, check=None,
           max_steps=EQUILIBRIUM_STEPS):
    """Static equilibrium by a free response, in rounds of t_settle seconds, until the
    largest state rate is below tol (or max_rounds are spent); returns (x, max rate).
    `check()` runs between rounds (it may raise to stop); a round needing more than
    `max_steps` integrator steps (a model far too stiff) ends in a SolverError."""
    F, rate_fn, lock = settle_tools(eq, t_settle, max_steps)
    x = np.asarray(x0, float)
    rate = np.inf
    for _ in range(max_rounds):
        (check or interrupt.check)()
        with lock:   # one integrator, possibly called from several threads
            x = np.array(_solver_call("equilibrium", F, x0=x, p=pvec)["xf"]).ravel()
        if not np.all(np.isfinite(x)):
            raise SolverError("equilibrium", "the free response became non-finite (unstable model)")
        rate = float(np.max(np.abs(np.array(rate_fn(x, pvec)))))
        if rate < tol:
            break
    return x, rate


def on_manifold(pm) -> bool:
    """Whether the pilot's state is a function of its configuration (`state_map`)."""
    return bool(pm.muscles) and pm.with_pilot and pm.soft_pivot and \
        not pm.options.activation_dynamics


def free_equilibrium(pm, pvec, t_settle=8.0, tol=1e-6, max_rounds=4):
    """End state of a free response of `pm` from its initial pose (`settle`)."""
    eq = pm.equations()
    return settle(eq, pvec, eq.state_vector(pm.initial_state(0.0)), t_settle, tol, max_rounds)[0]


def _balance(pm):
    """x(z, p), the state rates f(x(z, p), p), and those with their Jacobians in z and p,
    as CasADi functions built once per model."""
    cache = _cache(pm)
    if "balance" not in cache:
        eq = pm.equations()
        X = state_map(pm)
        z = ca.SX.sym("z", CONFIG_SIZE)
        rates = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.SX.zeros(1 + eq.u.numel()))
        F = ca.substitute(rates, eq.x, X(z, eq.p))
        cache["balance"] = (X, ca.Function("rates", [z, eq.p], [F]),
                            ca.Function("balance", [z, eq.p], [F, ca.jacobian(F, z)]),
                            ca.Function("balance_p", [z, eq.p], [ca.jacobian(F, z),
                                                                 ca.jacobian(F, eq.p)]))
    return cache["balance"]


def static_equilibrium(pm, pvec, z0=None, tol=1e-10, max_iter=40):
    """z with f(x(z, p), p) = 0 by damped Gauss-Newton from z0 (default: the configuration
    of the free-response equilibrium from the initial pose, the sweeps' starting point),
    until the largest state rate is below tol; returns (z, x, largest state rate left).
    Gauss-Newton takes a few steps from a nearby start. From a far one (the reference pose
    with the arm still to sag under gravity: the full step overshoots along the soft
    swivel of the arm, 1e6 times less stiff than the pivot) its line search crawls, so
    after CRAWL damped steps in a row Levenberg-Marquardt takes over (`_levenberg`, about
    0.07 s from the reference pose). A caller should still check the rate."""
    X, rates, fun, _ = _balance(pm)
    if z0 is None:
        z0 = configuration_of(pm, free_equilibrium(pm, pvec))
    zk, damped = np.array(z0, float), 0
    size = lambda zz: float(np.linalg.norm(np.array(rates(zz, pvec))))
    for _ in range(max_iter):
        r, J = (np.array(v) for v in fun(zk, pvec))
        if np.max(np.abs(r)) < tol:
            break
        step = np.linalg.lstsq(J, -r.ravel(), rcond=None)[0]
        r0, t = np.linalg.norm(r), 1.0
        while t > 1e-4 and not size(zk + t * step) < r0:   # backtrack (also from NaN)
            t *= 0.5
        damped = damped + 1 if t < 0.1 else 0
        if t <= 1e-4:
            break
        if damped >= CRAWL:
            zk = _levenberg(rates, fun, zk + t * step, pvec)
            break
        zk = zk + t * step
    r = np.array(rates(zk, pvec)).ravel()
    return zk, np.array(X(zk, pvec)).ravel(), float(np.max(np.abs(r)))


CRAWL = 3   # Gauss-Newton steps damped below 0.1 in a row before Levenberg-Marquardt


def _levenberg(rates, fun, z, pvec):
    """Levenberg-Marquardt (MINPACK, Jacobian scaling) on the force balance from z, to
    round-off; z unchanged if it ends no better."""
    from scipy.optimize import least_squares
    res = lambda zz: np.array(rates(zz, pvec)).ravel()
    sol = least_squares(res, z, jac=lambda zz: np.array(fun(zz, pvec)[1]), method="lm",
                        x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    better = np.all(np.isfinite(sol.fun)) and np.max(np.abs(sol.fun)) < np.max(np.abs(res(z)))
    return sol.x if better else z


def configuration_sensitivity(pm, z, pvec, param: str) -> np.ndarray:
    """dz/dp[param] at an equilibrium z by the implicit-function theorem: f(x(z, p), p) = 0
    for all p, so F_z dz = -F_p dp (consistent, solved in least squares: F_z is 104 x 7
    of full rank)."""
    Fz, Fp = (np.array(v) for v in _balance(pm)[3](z, pvec))
    sl = pm.equations().param_slices[param]
    return -np.linalg.lstsq(Fz, Fp[:, sl], rcond=None)[0]
