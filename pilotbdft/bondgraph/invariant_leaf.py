"""Nonlinear invariants of kinematic redundancy: the leaf of a state, exactly.

A bond graph integrates some flows twice in configuration-dependent frames: a joint's
relative-rotation quaternion integrates the relative angular velocity that the two body
attitudes also integrate; a muscle's path vector integrates the velocity difference of
two body-fixed points; a quaternion keeps its norm. Each redundancy is a conserved
quantity c(x_S) of a set of "kinematic" states S whose rates are linear in velocities:
at any configuration x_S, the rates f_S over all velocities, inputs and times span only a
subspace (the leaf's tangent), and the gradients of the k invariants span its annihilator.
`bondgraph.reduction` eliminates the linear ones; these are nonlinear (quaternion
products, rotated lever arms), so they stay as states and their values must be kept.

`invariant_leaf` finds the tangent from the generated equations, with no formula written
by hand: r = |S| - k columns of df_S/d(other states, inputs) span it (chosen by pivoted QR
at the reference state and checked at random ones), and r kept coordinates K of S
parametrise it. The leaf through a reference state x_ref is x_E = g(x_K), with g found by
integrating dx_E/ds = T(x) dx_K/ds, T = R_E R_K^-1, along the straight path in x_K from the
reference (RK4; a compiled CasADi function). `InvariantLeaf.gap(x)` = x_E - g(x_K) is
zero exactly on the leaf (to the integration error, fifth order in the distance), where a
first-order pin W^T (x - x_ref) = 0 errs to second order.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError

__all__ = ["InvariantLeaf", "LeafOptions", "SUPPORT_TOL", "invariant_leaf", "null_space_support"]

# A state is in the support of the left null space W when its largest entry there exceeds
# this share of W's largest. The rest is the equilibrium's error: the pilot's equilibrium
# solved to |f| ~ 3e-7 (the sweep's own tolerance) put entries of 1e-8 to 4e-8 on four
# states no invariant involves (an absolute 1e-8 then took them in, and no leaf was found),
# against 0.19 and up on the 41 that are kinematic. A state this rule drops wrongly is
# added back by `invariant_leaf`'s growth.
SUPPORT_TOL = 1e-5


def null_space_support(W, tol=SUPPORT_TOL) -> np.ndarray:
    """The rows (bool mask) of W, a basis of a left null space, that its support holds."""
    W = np.abs(np.asarray(W, float))
    m = np.max(W, axis=1, initial=0.0)
    return m > tol * max(float(np.max(m, initial=0.0)), 1e-300)


@dataclass
class InvariantLeaf:
    """The leaf of x_ref: x[eliminated] = g(x[kept]) for the states S = eliminated + kept
    (indices into the model's states); `count` invariants. `gap(x, p)` is x_E - g(x_K).
    `function`: the CasADi function (x, x_ref, p) -> gap behind it (x_ref an argument, so
    one function, or its native code, serves the leaf of any reference state)."""
    states: np.ndarray
    eliminated: np.ndarray
    kept: np.ndarray
    x_ref: np.ndarray
    steps: int
    function: ca.Function = field(repr=False)

    @property
    def count(self) -> int:
        """Number of invariants (dimension of the annihilator of the leaf's tangent)."""
        return int(self.eliminated.size)

    def gap(self, x, p) -> np.ndarray:
        """x_E - g(x_K): how far the state x is from the leaf, in the eliminated states."""
        return np.array(self.function(np.asarray(x, float), self.x_ref,
                                      np.asarray(p, float))).ravel()


@dataclass(frozen=True)
class LeafOptions:
    """How `invariant_leaf` finds and integrates the leaf.

    Parameters
    ----------
    steps : int
        RK4 steps of the leaf's integration along the straight path from the reference.
    samples : int
        Random states at which the tangent's dimension is checked.
    seed : int
        Seed of those random states.
    tol : float
        Rank tolerance (relative) of the null spaces and the tangent.

    Examples
    --------
    >>> LeafOptions(steps=8).samples
    3
    """
    steps: int = 2
    samples: int = 3
    seed: int = 5
    tol: float = 1e-9


def invariant_leaf(eq, p, x_ref, states=None, count=None, options: LeafOptions | None = None,
                   **changes) -> InvariantLeaf:
    """The leaf of the kinematic invariants through x_ref (see the module docstring).

    The default kinematic states are the support of the left null space of df/dx at x_ref
    among the states some rate depends on (x_ref must then be an equilibrium; pure
    integrals such as work feed nothing back and are left out). That support can miss a
    state whose gradient component vanishes at x_ref (sin phi at phi = 0), so S grows, one
    state at a time among those its rates depend on, until the tangent's dimension is the
    same at x_ref and at random states.

    Parameters
    ----------
    eq : Equations
        The model (`eq.xdot` in `eq.t`, `eq.x`, `eq.u`, `eq.p`).
    p : array_like
        Parameter vector.
    x_ref : array_like
        The reference state the leaf passes through.
    states : array_like of int, optional
        The kinematic states S, or some of them.
    count : int, optional
        The number of invariants expected (checked).
    options : LeafOptions, optional
        RK4 steps, random checks and rank tolerance.
    **changes
        Fields of `options` to replace, e.g. ``steps=8``.

    Returns
    -------
    InvariantLeaf

    Raises
    ------
    BondGraphError
        If no such S is found (the invariants are not of kinematic form, or need several
        states added at once) or the count disagrees.

    Examples
    --------
    A pendulum with (c, s) = (cos phi, sin phi): the leaf of (1, 0) is the unit circle.

    >>> from types import SimpleNamespace
    >>> t, x, u, q = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("u"), ca.SX.sym("p")
    >>> xdot = ca.vertcat(-x[1] * x[2], x[0] * x[2], -40 * x[1] - 2 * x[2] + u * x[0])
    >>> eq = SimpleNamespace(t=t, x=x, u=u, p=q, xdot=xdot, nx=3)
    >>> leaf = invariant_leaf(eq, [0.0], [1.0, 0.0, 0.0], steps=8)
    >>> leaf.count, bool(abs(leaf.gap([np.cos(0.05), np.sin(0.05), 3.0], [0.0])[0]) < 1e-12)
    (1, True)
    """
    base = LeafOptions() if options is None else options
    try:
        o = dataclasses.replace(base, **changes)
    except TypeError as exc:   # an unknown keyword
        raise TypeError(f"invariant_leaf(): {exc}") from None
    steps, samples, seed, tol = o.steps, o.samples, o.seed, o.tol
    x_ref, p = np.asarray(x_ref, float), np.asarray(p, float)
    nu = int(eq.u.numel())
    jac = ca.Function("leaf_jac", [eq.t, eq.x, eq.u, eq.p],
                      [ca.jacobian(eq.xdot, eq.x), ca.jacobian(eq.xdot, eq.u), eq.xdot])
    deps = np.array(ca.DM(ca.jacobian_sparsity(eq.xdot, eq.x), 1)).astype(bool)
    S = _kinematic_states(jac, deps, x_ref, p, nu, tol) if states is None else np.asarray(states, int)
    rng = np.random.default_rng(seed)
    scale = np.maximum(np.abs(x_ref), 0.1 * max(float(np.max(np.abs(x_ref), initial=0.0)), 1e-3))
    points = [(x_ref + 0.05 * scale * rng.standard_normal(x_ref.size), rng.standard_normal(nu))
              for _ in range(samples)]

    def check(S):   # (rank, columns) if the tangent has one dimension everywhere and count
        others = np.setdiff1d(np.arange(eq.nx), S)
        rank, cols = _tangent(jac, x_ref, p, np.zeros(nu), S, others, tol)
        ok = all(_tangent(jac, x, p, u, S, others, tol)[0] == rank for x, u in points)
        return (rank, cols) if ok and (count is None or S.size - rank == int(count)) else None
    found = check(S)
    while found is None:
        grown = [np.union1d(S, [j]) for j in np.nonzero(deps[S].any(axis=0))[0] if j not in S]
        S, found = next(((g, c) for g in grown for c in [check(g)] if c is not None), (S, None))
        if found is None:
            raise BondGraphError(f"no set of kinematic states around the {S.size} given has "
                                 f"{'' if count is None else f'{count} '}invariants of "
                                 f"kinematic form")
    rank, cols = found
    others = np.setdiff1d(np.arange(eq.nx), S)
    # the tangent basis R = df_S/d(chosen columns); eliminated the states that lie most in
    # its annihilator (pivoted QR of an orthonormal basis of it): a quaternion's w near the
    # identity, not a small vector part (x = sqrt(1 - w^2 - ...) bends sharply there, and
    # the leaf's RK4 error grew 300-fold); the kept ones then make R_K invertible
    J, Ju, _ = (np.array(m) for m in jac(0.0, x_ref, np.zeros(nu), p))
    R0 = np.hstack([J[np.ix_(S, others)], Ju[S]])[:, cols]
    R0 = R0 / np.maximum(np.linalg.norm(R0, axis=0), 1e-300)[None, :]
    from scipy.linalg import null_space   # here: see _kinematic_states
    elim_pos = _pivots(null_space(R0.T, rcond=tol).T, S.size - rank)
    kept_pos = np.setdiff1d(np.arange(S.size), elim_pos)
    gap = _gap_function(eq, S, others, cols, elim_pos, kept_pos, steps)
    return InvariantLeaf(S, S[elim_pos], S[kept_pos], x_ref, int(steps), gap)


def _kinematic_states(jac, deps, x_ref, p, nu, tol):
    J, _, f = (np.array(m) for m in jac(0.0, x_ref, np.zeros(nu), p))
    if np.linalg.norm(f) > 1e-6 * max(1.0, np.linalg.norm(J, 2) * np.linalg.norm(x_ref)):
        raise BondGraphError("x_ref is not an equilibrium: pass the kinematic states")
    fb = np.nonzero(deps.any(axis=0))[0]           # states some rate depends on
    # scipy.linalg imported where used: 0.2-0.4 s that a rerun, which finds no leaf, skips
    from scipy.linalg import null_space
    W = null_space(J[np.ix_(fb, fb)].T, rcond=tol)
    return fb[null_space_support(W)]


def _tangent(jac, x, p, u, S, others, tol):
    """(rank of the span of f_S over the other states, inputs and f_S itself at x; the
    columns of [df_S/dx_others, df_S/du] that span it, by pivoted QR)."""
    J, Ju, f = (np.array(m) for m in jac(0.3, x, u, p))
    Phi = np.hstack([J[np.ix_(S, others)], Ju[S]])
    full = np.hstack([Phi, f[S]])
    rows = np.maximum(np.linalg.norm(full, axis=1), 1e-300)[:, None]
    from scipy.linalg import svdvals   # here: see _kinematic_states
    sv = svdvals(full / rows)
    rank = int(np.sum(sv > tol * 1e3 * sv[0])) if sv.size else 0
    colscale = np.maximum(np.linalg.norm(Phi / rows, axis=0), 1e-300)
    return rank, _pivots(Phi / rows / colscale, rank)


TIE = 1e-8   # relative: remaining column norms this close count as equal in `_pivots`


def _pivots(M, k):
    """The k columns a pivoted QR of M picks (largest remaining norm first, modified
    Gram-Schmidt), sorted, with near-ties (within TIE) going to the lowest index. The
    model's symmetries make exact ties, which LAPACK breaks by round-off: a state changed
    by 1e-13 then chose other kept coordinates, whose leaf integrates less accurately."""
    A = np.array(M, float)
    chosen = []
    for _ in range(min(int(k), A.shape[1])):   # as LAPACK's piv[:k]: at most every column
        norms = np.linalg.norm(A, axis=0)
        norms[chosen] = -1.0
        j = int(np.flatnonzero(norms >= max(norms.max(), 0.0) * (1 - TIE))[0])
        chosen.append(j)
        if norms[j] > 0:   # a zero column (LAPACK's last pivots) projects nothing out
            q = A[:, j] / norms[j]
            A -= np.outer(q, q @ A)
    return np.sort(np.array(chosen, int))


def _gap_function(eq, S, others, cols, elim_pos, kept_pos, steps):
    """(x, x_ref, p) -> x_E - g(x_K): RK4 over s in [0, 1] of dx_E/ds = R_E R_K^-1 dx_K/ds on the
    straight path x_K(s) from the reference, other states held at the reference."""
    nu = int(eq.u.numel())
    vars_ = [eq.x[int(j)] for j in others] + [eq.u[int(j)] for j in range(nu)]
    R = ca.jacobian(eq.xdot[S.tolist()], ca.vertcat(*[vars_[int(c)] for c in cols]))
    T = ca.solve(R[kept_pos.tolist(), :].T, R[elim_pos.tolist(), :].T).T   # R_E R_K^-1
    T_fn = ca.Function("leaf_T", [eq.x, eq.u, eq.p], [T])
    xt, base, pp = (ca.MX.sym(k, n) for k, n in (("x", eq.nx), ("x_ref", eq.nx),
                                                  ("p", eq.p.numel())))
    E, K = S[elim_pos].tolist(), S[kept_pos].tolist()
    dK = xt[K] - base[K]
    keep = np.ones(eq.nx)
    keep[E + K] = 0.0
    put_K, put_E = np.zeros((eq.nx, len(K))), np.zeros((eq.nx, len(E)))
    put_K[K, np.arange(len(K))] = 1.0
    put_E[E, np.arange(len(E))] = 1.0

    def rate(s, y):   # the state on the path: x_ref, with x_K moved by s dK and x_E = y
        x = keep * base + ca.mtimes(ca.DM(put_K), base[K] + s * dK) + ca.mtimes(ca.DM(put_E), y)
        return ca.mtimes(T_fn(x, ca.DM.zeros(nu), pp), dK)
    y, h = base[E], 1.0 / int(steps)
    for i in range(int(steps)):
        s = i * h
        k1 = rate(s, y)
        k2 = rate(s + h / 2, y + h / 2 * k1)
        k3 = rate(s + h / 2, y + h / 2 * k2)
        k4 = rate(s + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("leaf_gap", [xt, base, pp], [xt[E] - y])
