"""Redundant-state elimination: the linear invariants of generated equations.

A bond graph often integrates one flow twice: a C element on the same 1-junction as
another, a muscle path vector whose rate is the velocity difference of two points that
rigid bodies also integrate (the velocity of a body-fixed point is a fixed affine
combination of the velocities of any four non-coplanar points of that body), a pivot
spring whose deflection rate is the negative of the stick's position rate. Each such
redundancy is a linear invariant: a constant row w with w^T f(t, x, u, p) = 0 for every
argument, so w^T x keeps its initial value on every trajectory.

`linear_invariants` finds them numerically, from rates sampled at random arguments
(the left null space of the row-scaled sample matrix); `reduce_states` eliminates one
state per invariant by substitution, x_E = c - M x_K, with the conserved values c as extra
parameters, and returns `ReducedEquations` with the maps between full and reduced states.
The bond graph stays the source: the reduction is recomputed from the generated equations,
never written by hand. Nonlinear invariants (quaternion norms, joint rotations tied to
body attitudes) are not linear and stay.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError

__all__ = ["LinearInvariants", "linear_invariants", "ReducedEquations", "reduce_states",
           "reduction_for"]


@dataclass
class LinearInvariants:
    """x[eliminated] + M @ x[kept] is constant on every trajectory (one row per invariant).
    `residual`: the largest |w^T f| / |f_eliminated| over fresh samples (the check)."""
    eliminated: np.ndarray
    kept: np.ndarray
    M: np.ndarray
    residual: float = 0.0

    @property
    def count(self) -> int:
        """Number of invariants (= states eliminated)."""
        return int(self.eliminated.size)

    def holds(self, eq, p, x_ref, samples=6, seed=3, tol=1e-9) -> bool:
        """Whether the relations still hold for eq at parameters p (rates at a few random
        points around x_ref): a cheap check before reusing them for another setting."""
        if eq.nx != self.kept.size + self.eliminated.size:
            return False
        F = _sample_rates(eq.function(), eq, np.asarray(x_ref, float), np.asarray(p, float),
                          samples, np.random.default_rng(seed), 0.05)
        return _relative_residual(self.M, F, self.eliminated, self.kept) <= tol

    def values(self, x) -> np.ndarray:
        """Conserved values c = x_E + M x_K of the full state x (columns: several states)."""
        x = np.asarray(x, float)
        return x[self.eliminated] + self.M @ x[self.kept]


def _sample_rates(fn, eq, x_ref, p, n_samples, rng, spread):
    """Rates at n_samples random (t, x, u), x spread around x_ref; rows = states."""
    scale = np.maximum(np.abs(x_ref), 0.1 * max(float(np.max(np.abs(x_ref), initial=0.0)), 1e-3))
    nu = int(eq.u.numel())
    cols = []
    for _ in range(20 * n_samples):
        x = x_ref + spread * scale * rng.standard_normal(x_ref.size)
        f = np.array(fn(rng.random(), x, rng.standard_normal(nu), p)).ravel()
        if np.all(np.isfinite(f)):
            cols.append(f)
        if len(cols) == n_samples:
            return np.array(cols).T
    raise BondGraphError("rates are not finite at most points near the reference state")


def _default_order(eq) -> np.ndarray:
    """Which states to eliminate first: states no rate depends on (pure integrals such as
    positions and work: eliminating them adds no dynamics), then later-generated elements
    before earlier ones."""
    used = np.array(ca.DM(ca.jacobian_sparsity(eq.xdot, eq.x), 1)).any(axis=0)
    n = eq.nx
    return np.concatenate([np.nonzero(~used)[0][::-1], np.nonzero(used)[0][::-1]])[:n]


def linear_invariants(eq, p=None, x_ref=None, order=None, seed=0, spread=0.05,
                      tol=1e-9) -> LinearInvariants:
    """The linear invariants of eq's rates at parameters p (default eq.p_default), found
    from rates at 1.5 n + 10 random points around x_ref (default eq.x0) and checked on as
    many fresh ones (BondGraphError if an identified relation fails there by more than
    sqrt(tol)). `order`: the preferred states to eliminate first (default
    `_default_order`). Coefficients below tol (relative, in rate units) are exact zeros."""
    if getattr(eq, "is_dae", False):
        raise BondGraphError("linear_invariants needs explicit equations (this model is a DAE)")
    n = eq.nx
    p = np.asarray(eq.p_default if p is None else p, float)
    x_ref = np.asarray(eq.x0 if x_ref is None else x_ref, float)
    fn = eq.function()
    rng = np.random.default_rng(seed)
    F = _sample_rates(fn, eq, x_ref, p, int(1.5 * n) + 10, rng, spread)
    s = np.linalg.norm(F, axis=1)
    s = np.where(s > 0, s, 1.0)
    U, sv, _ = np.linalg.svd(F / s[:, None])
    rank = int(np.sum(sv > tol * sv[0])) if sv.size else 0
    Ws = U[:, rank:].T                       # rows: w_s with w_s^T (F / s) = 0
    Wt = Ws / s[None, :]                     # the same invariants for x: w^T F = 0
    order = _default_order(eq) if order is None else np.asarray(order, int)
    elim = _pivots(Ws, order)
    kept = np.setdiff1d(np.arange(n), elim)
    M = np.linalg.solve(Wt[:, elim], Wt[:, kept]) if elim.size else np.zeros((0, n))
    M = _refit(M, F, elim, kept, s, tol)
    check = _sample_rates(fn, eq, x_ref, p, int(1.5 * n) + 10, rng, spread)
    res = _relative_residual(M, check, elim, kept)
    if res > np.sqrt(tol):
        raise BondGraphError(f"linear invariants did not hold on fresh samples "
                             f"(relative residual {res:.1e})")
    return LinearInvariants(elim, kept, M, res)


def _pivots(Ws, order) -> np.ndarray:
    """First columns of Ws (orthonormal rows, scaled states) in `order` that add a
    direction (residual above 1e-6 after projecting out the chosen ones): one state per
    invariant. Columns of states an invariant does not involve are round-off."""
    k = Ws.shape[0]
    basis, chosen = np.zeros((k, 0)), []
    for j in order:
        if len(chosen) == k:
            break
        v = Ws[:, int(j)] - basis @ (basis.T @ Ws[:, int(j)])
        if np.linalg.norm(v) > 1e-6:
            basis = np.hstack([basis, (v / np.linalg.norm(v))[:, None]])
            chosen.append(int(j))
    if len(chosen) < k:
        raise BondGraphError("could not choose a state to eliminate for every invariant")
    return np.array(sorted(chosen), int)


def _refit(M, F, elim, kept, s, tol):
    """Zero the coefficients that are round-off (in units of the eliminated state's rate)
    and refit each row on its support by least squares: f_E = -M f_K on the samples."""
    M = M.copy()
    for r, e in enumerate(elim):
        support = np.nonzero(np.abs(M[r]) * s[kept] > tol * s[e])[0]
        M[r] = 0.0
        if support.size:
            sol = np.linalg.lstsq(F[kept[support]].T, -F[e], rcond=None)[0]
            M[r, support] = sol
    return M


def _relative_residual(M, F, elim, kept) -> float:
    if not elim.size:
        return 0.0
    R = F[elim] + M @ F[kept]
    scale = np.maximum(np.linalg.norm(F[elim], axis=1), 1e-300)
    return float(np.max(np.linalg.norm(R, axis=1) / scale))


@dataclass
class ReducedEquations:
    """Equations on the kept states x_K; the eliminated ones are x_E = c - M x_K with the
    conserved values c appended to the parameters (p_r = [p; c]). Offers the attributes
    the analyses use (t, x, u, p, xdot, nx, function(), input_slices, state_slices of the
    fully kept elements) plus the maps `reduce_state`, `expand_state`, `parameters`."""
    full: object
    invariants: LinearInvariants
    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    state_slices: dict = field(default_factory=dict)
    input_slices: dict = field(default_factory=dict)
    input_names: list = field(default_factory=list)

    is_dae = False

    @property
    def nx(self) -> int:
        """Number of kept states."""
        return int(self.x.numel())

    @property
    def kept(self) -> np.ndarray:
        """Full-state indices of the reduced states, in order."""
        return self.invariants.kept

    def function(self, name="ode"):
        """(t, x_r, u, p_r) -> x_r' as a CasADi Function."""
        return ca.Function(name, [self.t, self.x, self.u, self.p], [self.xdot],
                           ["t", "x", "u", "p"], ["xdot"])

    def through(self, full_fn: ca.Function, name="ode_reduced") -> ca.Function:
        """(t, x_r, u, p_r) -> x_r' evaluated by full_fn, a function of the full equations
        with the signature of `function()` (e.g. native code of it): the full state is
        expanded from x_r and c, and the kept rates are returned. Equal to `function()`
        up to round-off; it lets one compiled full function serve every reduction."""
        args, x_full, p_full = self.symbolic_expansion()
        rates = full_fn(args[0], x_full, args[2], p_full)[self.kept.tolist()]
        return ca.Function(name, args, [rates], ["t", "x", "u", "p"], ["xdot"])

    def jacobian_through(self, full_jac: ca.Function, name="lin_reduced") -> ca.Function:
        """(t, x_r, u, p_r) -> (dx_r'/dx_r, dx_r'/du) from full_jac, a function (t, x, u, p)
        -> (df/dx, df/du) of the full equations, by the chain rule through the expansion
        x = P x_r + Q c (so one compiled full Jacobian serves every reduction)."""
        args, x_full, p_full = self.symbolic_expansion()
        Jx, Ju = full_jac(args[0], x_full, args[2], p_full)
        K = self.kept.tolist()
        P, _ = self.expansion()
        return ca.Function(name, args, [ca.mtimes(Jx[K, :], ca.DM(P)), Ju[K, :]])

    def symbolic_expansion(self):
        """([t, x_r, u, p_r] as MX symbols, the full state P x_r + Q c, the model's p)."""
        count = self.invariants.count
        t, x, u, p = (ca.MX.sym(k, v.numel()) for k, v in
                      (("t", self.t), ("x", self.x), ("u", self.u), ("p", self.p)))
        npf = int(self.p.numel()) - count
        P, Q = self.expansion()
        x_full = ca.mtimes(ca.DM(P), x)
        if count:
            x_full = x_full + ca.mtimes(ca.DM(Q), p[npf:])
        return [t, x, u, p], x_full, p[:npf]

    def expansion(self):
        """(P, Q) with full state = P x_r + Q c."""
        inv, nf = self.invariants, self.full.nx
        P, Q = np.zeros((nf, self.nx)), np.zeros((nf, inv.count))
        P[inv.kept, np.arange(self.nx)] = 1.0
        if inv.count:
            P[inv.eliminated] = -inv.M
            Q[inv.eliminated, np.arange(inv.count)] = 1.0
        return P, Q

    def parameters(self, p, x_ref) -> np.ndarray:
        """p_r = [p; c] with c the conserved values of the full state x_ref."""
        return np.concatenate([np.asarray(p, float), self.invariants.values(x_ref)])

    def reduce_state(self, x) -> np.ndarray:
        """The kept components of full state(s) x (states along axis 0)."""
        return np.asarray(x, float)[self.kept]

    def expand_state(self, x_r, p_r) -> np.ndarray:
        """The full state(s) from reduced state(s) x_r and p_r (which carries c)."""
        inv = self.invariants
        x_r = np.asarray(x_r, float)
        c = np.asarray(p_r, float)[-inv.count:] if inv.count else np.zeros(0)
        shape = (self.full.nx,) + x_r.shape[1:]
        x = np.zeros(shape)
        x[inv.kept] = x_r
        cc = c.reshape((-1,) + (1,) * (x_r.ndim - 1))
        x[inv.eliminated] = cc - inv.M @ x_r
        return x

    def index(self, full_index: int) -> int:
        """Reduced index of the full state full_index (ValueError if it was eliminated)."""
        hit = np.nonzero(self.kept == int(full_index))[0]
        if not hit.size:
            raise ValueError(f"state {full_index} was eliminated")
        return int(hit[0])


def reduce_states(eq, p=None, x_ref=None, invariants: LinearInvariants = None,
                  **options) -> ReducedEquations:
    """Eliminate eq's linear invariants (computed by `linear_invariants(eq, p, x_ref,
    **options)` unless given) by substitution into the rates of the kept states."""
    inv = invariants or linear_invariants(eq, p, x_ref, **options)
    xs = [eq.x[int(j)] for j in range(eq.nx)]
    x_k = ca.vertcat(*[xs[j] for j in inv.kept])
    c = ca.SX.sym("c", inv.count)
    xdot_k = ca.vertcat(*[eq.xdot[int(j)] for j in inv.kept])
    if inv.count:
        x_e = ca.vertcat(*[xs[j] for j in inv.eliminated])
        xdot_k = ca.substitute(xdot_k, x_e, c - ca.mtimes(ca.DM(inv.M), x_k))
    slices = {}
    for name, sl in getattr(eq, "state_slices", {}).items():
        pos = [np.nonzero(inv.kept == j)[0] for j in range(sl.start, sl.stop)]
        if all(q.size for q in pos) and pos[-1][0] - pos[0][0] == sl.stop - sl.start - 1:
            slices[name] = slice(int(pos[0][0]), int(pos[-1][0]) + 1)
    return ReducedEquations(eq, inv, eq.t, x_k, eq.u, ca.vertcat(eq.p, c), xdot_k, slices,
                            dict(getattr(eq, "input_slices", {})),
                            list(getattr(eq, "input_names", [])))


def reduction_for(eq, pvec, x_eq):
    """The model's linear-invariant reduction (`reduce_states`), found once per
    Equations object at its own initial state and default parameters and kept on it, for
    every setting at whose parameters pvec its relations hold. Where they do not, the
    setting's own, found at (pvec, x_eq) and kept for that point only: a reduction found
    at one setting's point and reused for the next (as before) made results depend on
    which setting came first, by 1e-12. A stand-in without an initial state keeps the
    first it finds."""
    from pilotbdft.bondgraph.memo import memo
    own = getattr(eq, "x0", None) is not None     # (a stand-in may have none)
    red = memo(eq, "linear_reduction", lambda: reduce_states(
        eq, np.asarray(eq.p_default, float), np.asarray(eq.x0, float)) if own
        else reduce_states(eq, pvec, x_eq))
    point = (np.asarray(pvec, float).tobytes(), np.asarray(x_eq, float).tobytes())
    # (checked once per point: ~3 ms on the pilot)
    if memo(red, ("holds_at", point), lambda: bool(red.invariants.holds(eq, pvec, x_eq))):
        return red
    return memo(eq, ("point_reduction", point), lambda: reduce_states(eq, pvec, x_eq))
