"""The operating point: the static equilibrium the pilot holds, and the reflex lengths.

With the reflex measured about the operating point (the default reading of eq. 57),
x = (l - l_op)/l_norm and l_op = l(x_eq): the stretch is zero at the equilibrium, so there
a = clip(a0) = a0 whatever kp and kv, and the equilibrium is that of the model with the
reflex switched off. The two depend on each other only through that identity, which makes
the joint solve exact: settle the kp = kv = 0 model, read the muscle lengths, and set them as
`l_op`. The equilibrium then holds for every kp, kv (checked by `OperatingPoint.rate`).

`equilibrium_sensitivity` gives dx_eq/dp by the implicit-function theorem, so gradients of
anything evaluated at (or started from) the operating point can include the dependence of
l_op on a0 (used by the gradient optimiser).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from . import interrupt
from .bdft import EQUILIBRIUM_STEPS, _solver_call   # bounded steps, named failures, Ctrl-C
from .compiled import free_integrator

_TOOLS = {}   # id(eq) -> (eq, compiled functions): built once per model, not per call


def _tools(eq, t_settle):
    """Settling integrator, rate and Jacobian functions of eq (cached)."""
    key = (id(eq), float(t_settle))
    hit = _TOOLS.get(key)
    if hit is None or hit[0] is not eq:
        u = ca.SX.zeros(eq.u.numel())
        xdot = ca.substitute(eq.xdot, eq.u, u)
        hit = (eq, {"settle": free_integrator(eq, np.array([0.0, t_settle]),
                                              max_num_steps=EQUILIBRIUM_STEPS),
                    "rate": ca.Function("rate", [eq.x, eq.p], [xdot]),
                    "jac": ca.Function("dfdx", [eq.x, eq.p], [ca.jacobian(xdot, eq.x),
                                                             ca.jacobian(xdot, eq.p)])})
        _TOOLS[key] = hit
    return hit[1]


def equilibrium(eq, p, x0, t_settle=8.0, tol=1e-6, max_rounds=4):
    """Static equilibrium by a free response in rounds of t_settle seconds until the
    largest state rate is below tol (as analysis.bdft.equilibrium, with the integrator
    compiled once per model); returns (x, max rate)."""
    tools = _tools(eq, t_settle)
    x = np.asarray(x0, float)
    for _ in range(max_rounds):
        interrupt.check()
        x = np.array(_solver_call("equilibrium", tools["settle"], x0=x, p=p)["xf"]).ravel()
        rate = float(np.max(np.abs(np.array(tools["rate"](x, p)))))
        if rate < tol:
            break
    return x, rate

__all__ = ["OperatingPoint", "operating_point", "equilibrium_sensitivity", "activations_at",
           "reflex_params", "complete_params"]


@dataclass
class OperatingPoint:
    """Static equilibrium x, the full parameter vector p (l_op filled in), the muscle
    lengths and activations there, and the largest state rate left (convergence)."""
    x: np.ndarray
    p: np.ndarray
    l_op: np.ndarray
    activations: np.ndarray
    rate: float
    reading: str

    @property
    def share_active(self) -> float:
        """Share of muscles with 0 < a < 1 (not clipped) at the operating point."""
        a = self.activations
        return float(np.mean((a > 1e-9) & (a < 1 - 1e-9))) if a.size else float("nan")


def _with(eq, p, **values):
    p = np.array(p, float)
    for k, v in values.items():
        if k in eq.param_slices:
            p[eq.param_slices[k]] = v
    return p


def activations_at(pm, x, p) -> np.ndarray:
    """Activation of every muscle (the `*.a` outputs) at state x, parameters p."""
    if not pm.muscles:
        return np.zeros(0)
    eq = pm.equations()
    key = (id(eq), "activations")
    hit = _TOOLS.get(key)
    if hit is None or hit[0] is not eq:
        expr = ca.vertcat(*[eq.outputs[f"{mu['name']}.a"] for mu in pm.muscles])
        hit = _TOOLS[key] = (eq, ca.Function("a", [eq.t, eq.x, eq.u, eq.p], [expr]))
    return np.array(hit[1](0.0, x, np.zeros(eq.u.numel()), p)).ravel()


def operating_point(pm, p, x_start=None, t_settle=8.0, tol=1e-6) -> OperatingPoint:
    """Equilibrium and reflex lengths of `pm` for the parameter vector p (any l_op in p is
    replaced for the operating-point reading). `x_start` (default: the reference posture at
    stick angle 0) sets the conserved quantities; a previous equilibrium is a good start."""
    eq = pm.equations()
    x0 = eq.state_vector(pm.initial_state(0.0)) if x_start is None else np.asarray(x_start, float)
    reading = pm.reflex_reference if pm.muscles else "none"
    if reading == "operating_point":
        x, _ = equilibrium(eq, _with(eq, p, kp=0.0, kv=0.0), x0, t_settle, tol)
        p = _with(eq, p, l_op=pm.muscle_lengths(x))
    else:
        x, _ = equilibrium(eq, p, x0, t_settle, tol)
        p = np.array(p, float)
    rate = float(np.max(np.abs(np.array(_tools(eq, t_settle)["rate"](x, p)))))
    lengths = pm.muscle_lengths(x) if pm.muscles else np.zeros(0)
    return OperatingPoint(x, p, lengths, activations_at(pm, x, p), rate, reading)


def reflex_params(pm, p, x_start=None) -> np.ndarray:
    """p with l_op at the operating point when the model's reading asks for it (else p
    unchanged): the hook every consumer that builds a parameter vector calls. `x_start` as
    in `operating_point` (another pilot's pose when p holds its symbolic quantities)."""
    if not pm.muscles or pm.reflex_reference != "operating_point":
        return np.asarray(p, float)
    return operating_point(pm, p, x_start).p


def complete_params(pm, values: dict, x_start=None) -> tuple:
    """Parameter vector for `values` (alpha, kp, kv, a0, ...) with l_op set as the reading
    requires, and the equilibrium: returns (p, x_eq)."""
    op = operating_point(pm, pm.equations().param_vector(values), x_start)
    return op.p, op.x


def equilibrium_sensitivity(eq, x, p, param: str, rcond=1e-9) -> np.ndarray:
    """dx_eq/dp[param] at an equilibrium (x, p), by the implicit-function theorem.

    The model's state is redundant (muscle vectors, positions and quaternions integrate
    velocities that the attitudes already fix), so A = df/dx is singular. Along the free
    motion every conserved quantity c(x) keeps its value, and their gradients span the left
    null space N of A (N^T A = 0). The equilibrium moves so that f stays zero and no
    conserved quantity changes: [A; N^T] dx = [-df/dp; 0], solved in least squares (the
    remaining freedom, e.g. the work integrals, which nothing depends on, gets the
    minimum-norm value)."""
    sl = eq.param_slices[param]
    A, Bp = (np.array(M) for M in _tools(eq, 8.0)["jac"](x, p))
    N = scipy.linalg.null_space(A.T, rcond=rcond)
    M = np.vstack([A, N.T])
    rhs = np.vstack([-Bp[:, sl], np.zeros((N.shape[1], sl.stop - sl.start))])
    return scipy.linalg.lstsq(M, rhs, lapack_driver="gelsy")[0]
