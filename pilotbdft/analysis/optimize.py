"""Initial muscle activations a0 by minimising the chapter's cost, eq. (59):

    J = int_0^T |x(t) - x_d|^2 + (sum_i W_i(t))^2 dt

over a free response that starts with the stick `theta0` off centre (the arm following it
in a consistent pose). x stacks the three joints' rotation vectors (2 vec(q_dev), rad) and
the stick angle; x_d is the reference posture (all zero); W_i is each muscle's work,
eq. (55), a state of the model. Weights q (posture) and p (work) as eq. (58).

Two methods:
* ``nelder-mead``: the chapter's, derivative-free over p with a0 = |sin p|, from a0 = 0.
* ``gradient``: bounded L-BFGS-B on a0 in [0, 1] with the exact gradient of J from
  CVODES sensitivities through CasADi, from several starts.
"""
from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from .compiled import free_integrator

METHODS = ("gradient", "nelder-mead")


@contextlib.contextmanager
def _quiet_stderr():
    """Silence C-level stderr (file descriptor 2) for the duration of the block."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


@dataclass
class OptimResult:
    a0: list
    labels: list
    J: float
    method: str
    iterations: int
    evaluations: int
    wall_time_s: float
    posture_error_rad: float
    settings: dict
    history: list = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)


def posture_vector(pm, x):
    """Joint rotation vectors (shoulder, elbow, wrist; rad) and the stick angle from x."""
    eq = pm.equations()
    parts = []
    for name in ("shoulder", "elbow", "wrist"):
        sl = eq.state_slices[pm.joint_springs[name].name]
        q = x[sl]
        parts.append(2 * q[1:4])
    parts.append(x[eq.state_slices[pm.stick_state]])
    return ca.vertcat(*parts) if isinstance(x, (ca.SX, ca.MX)) else np.concatenate(parts)


class CostFunction:
    """J(a0) and its gradient for fixed kp, kv, alpha (one CasADi graph, reused)."""

    def __init__(self, pm, kp=0.0, kv=0.0, alpha=1.0, theta0=0.02, T=6.0, q=1.0, p=1.0,
                 rtol=1e-6, atol=1e-8, criterion="work"):
        eq = pm.equations()
        self.pm, self.eq, self.T = pm, eq, float(T)
        self.n = len(pm.muscles)
        if self.n == 0:
            raise ValueError("the model has no muscles to optimise")
        x = eq.x
        work = ca.vertcat(*[x[eq.state_slices[mu["work"].name]] for mu in pm.muscles])
        dev = posture_vector(pm, x)
        if criterion == "work":      # eq. (59)
            effort = ca.sum1(work) ** 2
        elif criterion == "stress":  # muscle stress ~ tension / f0 (f0 ~ PCSA x specific tension)
            effort = ca.sum1(ca.vertcat(*[(eq.outputs[f"{mu['name']}.tension"] / mu["muscle"].f0) ** 2
                                          for mu in pm.muscles]))
        else:
            raise ValueError(f"criterion must be 'work' or 'stress', got {criterion!r}")
        integrand = q * ca.sumsqr(dev) + p * effort
        F = free_integrator(eq, np.array([0.0, self.T]), rtol, atol, quadrature=integrand)
        F_fwd = free_integrator(eq, np.array([0.0, self.T]), rtol, atol, quadrature=integrand,
                                forward_ad=True)
        self.x0 = eq.state_vector(pm.initial_state(theta0))
        base = eq.param_vector({"kp": kp, "kv": kv, "alpha": alpha})
        sl = eq.param_slices["a0"]
        a0 = ca.MX.sym("a0", self.n)
        pvec = ca.vertcat(ca.DM(base[:sl.start]), a0, ca.DM(base[sl.stop:]))
        sol = F(x0=self.x0, p=pvec)
        J = sol["qf"]
        self.f = ca.Function("J", [a0], [J])
        self.fg = ca.Function("J_grad", [a0], [J, ca.gradient(J, a0)])
        J_fwd = F_fwd(x0=self.x0, p=pvec)["qf"]
        self.fg_forward = ca.Function("J_grad_fwd", [a0], [J_fwd, ca.jacobian(J_fwd, a0).T])
        self.final = ca.Function("xT", [a0], [sol["xf"]])
        self.evaluations = 0
        self.adjoint_failures = 0
        self.settings = dict(kp=kp, kv=kv, alpha=alpha, theta0=theta0, T=T, q=q, p=p,
                             criterion=criterion)

    def __call__(self, a0):
        self.evaluations += 1
        return float(self.f(np.asarray(a0, float)))

    def value_and_grad(self, a0):
        """Adjoint sensitivities; if the backward solve fails (CVODES too much work near a
        kink of the activation clip), forward sensitivities of the same J."""
        self.evaluations += 1
        try:
            with _quiet_stderr():  # SUNDIALS/CasADi print the failed call's inputs
                J, g = self.fg(np.asarray(a0, float))
        except RuntimeError:
            self.adjoint_failures += 1
            J, g = self.fg_forward(np.asarray(a0, float))
        return float(J), np.array(g).ravel()

    def posture_error(self, a0):
        xT = np.array(self.final(np.asarray(a0, float))).ravel()
        return float(np.linalg.norm(posture_vector(self.pm, xT)))


def optimize_activations(pm, method="gradient", kp=0.0, kv=0.0, alpha=1.0, theta0=0.02,
                         T=6.0, starts=1, maxiter=200, seed=0, callback=None,
                         smooth_clip=1e-3, criterion="work") -> OptimResult:
    """Minimise J over a0. The gradient method runs on a copy of the model whose activation
    clip is smoothed (softplus, width `smooth_clip`) so the sensitivities exist everywhere;
    the reported J is that of the model given (hard clip)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    pm_given = pm
    if method == "gradient" and smooth_clip and pm.options.get("smooth_clip") is None:
        from ..pilot.assembly import build_pilot_model
        pm = build_pilot_model(pm.params, smooth_clip=smooth_clip, **{
            k: v for k, v in pm.options.items()
            if k in ("gravity", "normalisation", "activation_dynamics", "reflex_input")})
    cost = CostFunction(pm, kp, kv, alpha, theta0, T, criterion=criterion)
    tic = time.perf_counter()
    history = []
    if method == "nelder-mead":
        def fun(pp):
            J = cost(np.abs(np.sin(pp)))
            history.append(J)
            if callback:
                callback(len(history), J)
            return J
        sol = minimize(fun, np.zeros(cost.n), method="Nelder-Mead",
                       options={"maxfev": maxiter * cost.n, "xatol": 1e-4, "fatol": 1e-10,
                                "adaptive": True})
        best, J, nit = np.abs(np.sin(sol.x)), float(sol.fun), int(sol.nit)
    else:
        rng = np.random.default_rng(seed)
        x_starts = [np.zeros(cost.n), np.full(cost.n, 0.05)]
        x_starts += [rng.uniform(0, 0.3, cost.n) for _ in range(max(0, starts - 2))]
        best, J, nit = None, np.inf, 0

        def fg(a):
            val, g = cost.value_and_grad(a)
            history.append(val)
            if callback:
                callback(len(history), val)
            return val, g
        for xs in x_starts[:max(1, starts)]:
            sol = minimize(fg, xs, jac=True, method="L-BFGS-B", bounds=[(0, 1)] * cost.n,
                           options={"maxiter": maxiter, "ftol": 1e-12, "gtol": 1e-9})
            nit += int(sol.nit)
            if sol.fun < J:
                best, J = np.clip(sol.x, 0, 1), float(sol.fun)
    if method == "gradient" and cost.pm is not pm_given:
        hard = CostFunction(pm_given, kp, kv, alpha, theta0, T, criterion=criterion)
        J, cost_final = hard(best), hard
    else:
        cost_final = cost
    return OptimResult([float(v) for v in best], pm.muscle_labels, J, method, nit,
                       cost.evaluations, time.perf_counter() - tic, cost_final.posture_error(best),
                       cost.settings, history)


OPTIMIZER_REVISION = 2  # bump when the optimiser's defaults change: invalidates caches
