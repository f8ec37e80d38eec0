"""Periodic steady state solved directly: harmonic balance with alternating frequency-time
evaluation (AFT).

The response to a(t) = A sin(2 pi f t) is sought as x(t) = X_0 + sum_k 2 Re(X_k e^{jk w t}),
k <= H, sampled at N = 2 H + 2 points of one period. Each iteration evaluates the generated
right-hand side at the N points (one mapped CasADi call), transforms it (FFT) and corrects
every harmonic by a Newton step whose Jacobian is that of the static equilibrium,

    X_k <- X_k + (jkw I - A)^-1 (F_k - jkw X_k),

accelerated by Anderson mixing. By default the step is coupled (`periodic_coupling`): the
orbit's Jacobian J(t) replaces A on A's dynamic modes, the discrete Newton step there
(pilot, 20 frequencies: 156 -> 78 iterations at 1 m/s^2, 498 -> 110 at 5 m/s^2).
(jkw I - A)^-1 comes from the modal split of A (once per setting): distinct non-zero
eigenvalues, plus a nilpotent zero cluster (index <= 2) that the model's redundant states
(quaternion norms, muscle path vectors, joint rotations tied to body attitudes) bring.
Those states carry exact conservation laws, so the periodic orbits form a family; the one
time marching reaches from the equilibrium keeps the conserved values of the equilibrium,
and a pin (`periodic_pin`) fixes the mean harmonic on them: exactly, on the equilibrium's
leaf, when the invariants are of kinematic form (the pilot), else by a second-order drift
formula. States that feed back into no rate (work integrals, body positions) are left out,
and by default the linear invariants are eliminated first (`bondgraph.reduction`: on the
pilot 40 of them, 104 -> 64 states, 79 -> 48 that feed back), so only the nonlinear
ones need pinning.

N starts at `n_points` (or at what the orbit the sweep continues from needed) and grows,
while the top harmonics still hold more than `harmonic_tol` of the first, to the count
the decay of the coefficients asks (`periodic_samples.harmonics_needed`), judged as soon
as the residual is below `probe_tol` (the coefficients are settled by then; converging
fully at too few harmonics first cost ~30 iterations per frequency at 5 m/s^2). Stability: Floquet
multipliers of the dynamic modes, from the monodromy matrix of the variational equation
over one period (exponential midpoint rule with the Jacobian at `floquet_points` instants,
projected on the non-zero modes of A; the conserved directions have multiplier 1 and are
not listed).

A model with an exact-form reflex delay (`pm.equations().delay_line`) is solved with the
delay taken exactly, a factor e^(-j k w tau) per harmonic of the delayed signals
(`steady.delayed.DelayTerms`; the coupled step without the delay's own coupling, no
Floquet multipliers).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from pilotbdft.bondgraph.reduction import reduction_for
from pilotbdft.analysis.buffered import Buffered
from pilotbdft.analysis.linear.modal import (ModalSplit, _feedback_states, input_direction,
                                             linearize, modal_split)
from pilotbdft.analysis.steady.coupling import HillCoupling
from pilotbdft.analysis.steady.delayed import delay_terms
from pilotbdft.analysis.steady.options import HarmonicBalanceOptions, hb_options
from pilotbdft.analysis.steady.pin import conserved_pin
from pilotbdft.analysis.steady.setup_cache import point_key
from pilotbdft.io.kept import kept_arrays
from pilotbdft.analysis.steady.samples import (flag as _flag, follow_first_harmonic as _follow,
                                               harmonic_tail as _harmonic_tail, harmonics_needed as
                                               _harmonics_needed, output_grid as _output_grid,
                                               resample as _resample, trig_eval as _trig_eval,
                                               upsample as _upsample)
from pilotbdft.analysis.steady.space import FullSpace, kept, model_jacobian, prepare_model
from pilotbdft.analysis.steady.tolerances import HB_TOL, PIN_DECAY

__all__ = ["HB_TOL", "PIN_DECAY", "PeriodicSolution", "PeriodicProblem", "reduction_for",
           "prepare_model", "HarmonicBalanceOptions"]


@dataclass
class PeriodicSolution:
    """One frequency: the same fields as `bdft.SteadyState` (tau in cycles, theta the stick
    angle over `cycles` periods) plus harmonic-balance diagnostics."""
    freq: float
    tau: np.ndarray
    theta: np.ndarray
    cycles_used: int            # marched cycles: 0 for harmonic balance
    converged: bool
    change: float               # final relative residual of the harmonic-balance equations
    x_final: np.ndarray = field(repr=False, default=None)  # state at tau = 0 (full vector)
    iterations: int = 0
    harmonics: int = 0          # harmonics solved for (H)
    harmonics_significant: int = 0  # of those, holding more than harmonic_tol of the first
    floquet: np.ndarray = field(repr=False, default=None)
    flag: str = ""              # "", "unstable", "period-doubling", "not converged"
    # the conserved quantities held exactly (`periodic_pin`: on the leaf, or none to
    # hold), or only to second order (the drift pin)
    pin_exact: bool = True
    oversample: int = 1         # the rates sampled at this many times N instants
    states: np.ndarray = field(repr=False, default=None)   # reduced states on one period
    # (Hz, reduced states) of the last converged solution up to this one: periodic_sweep
    carry: tuple = field(repr=False, default=None)

    @property
    def stable(self) -> bool:
        """All dynamic Floquet multipliers inside the unit circle (None if not computed)."""
        if self.floquet is None:
            return None
        return bool(np.max(np.abs(self.floquet), initial=0.0) < 1.0)


class PeriodicProblem:
    """Harmonic balance for one setting (model, equilibrium, parameters, amplitude).
    `reduce`: solve on the equations with their linear invariants eliminated (unless that
    would eliminate the output state; the solution's x_final is the full state either
    way, `states` the reduced ones). `pin`: how the conserved quantities are kept
    (`periodic_pin.conserved_pin`: "auto" is the exact leaf when the model has one).
    `coupled`: the step with the orbit's Jacobian on the dynamic modes
    (`periodic_coupling.HillCoupling`); False: the equilibrium's Jacobian alone."""

    def __init__(self, eq, x_eq, pvec, amplitude, axis="lateral", output_index=None,
                 threads=None, pin="auto", reduce=True, coupled=True):
        out = 0 if output_index is None else int(output_index)
        self.full_eq, self.reduction = eq, None
        # what the point determines (A, B, the pin's leaf) is kept between processes
        self.point_key = point_key(eq, pvec, x_eq, bool(reduce), out)
        if reduce:   # solve on the equations without their linear invariants
            self.reduction = reduction_for(eq, pvec, x_eq)
            if out in self.reduction.invariants.eliminated:   # the output must stay a state
                self.reduction = None
        if self.reduction is not None:
            eq, pvec = self.reduction, self.reduction.parameters(pvec, x_eq)
            x_eq, out = self.reduction.reduce_state(x_eq), self.reduction.index(out)
        self.eq, self.x_eq = eq, np.asarray(x_eq, float)
        self.pvec, self.amp = np.asarray(pvec, float), float(amplitude)
        self.u_dir, self.axis = input_direction(eq, axis), axis
        self.idx = kept(eq, "_feedback_idx", lambda: _feedback_states(eq))
        hit = np.nonzero(self.idx == out)[0]
        if hit.size == 0:
            raise ValueError(f"output state {out} feeds back into no rate; nothing to solve")
        self.out = int(hit[0])
        AB = kept_arrays("steady", "linear", self.point_key,
                         lambda: dict(zip("AB", linearize(eq, self.x_eq, self.pvec))))
        A, B = AB["A"], AB["B"]
        self.A = A[np.ix_(self.idx, self.idx)]
        self.b = B[self.idx] @ self.u_dir
        self.split: ModalSplit = modal_split(self.A)
        n = self.idx.size
        W = self.split.left_null
        self.W = W
        # (U, L): a real basis U of the dynamic modes' span and L with L U = I, zero on
        # the conserved directions (the Floquet and coupled steps act on these modes)
        V, Wl = self.split.right, self.split.left
        if V.shape[1]:
            U = sla.orth(np.hstack([V.real, V.imag]))
            self.modes = U, np.linalg.pinv(U) @ np.real(V @ Wl.conj().T)
        else:
            self.modes = np.zeros((n, 0)), np.zeros((0, n))
        self.M0_pinv = np.linalg.pinv(np.vstack([self.A, W.T]), rcond=1e-10)
        # one thread by default: a call is ~0.6 ms of native code, too little for a thread
        # hand-off to pay on a shared 2-core machine (16 points: 0.73 ms wall serial, 2.2 ms
        # on 2 threads at load 2.4)
        self.threads = int(threads or 1)
        self._rhs = {}
        self._space = FullSpace(eq, self.x_eq, self.pvec, self.idx)
        self.n = n
        self.delay = delay_terms(self, B)   # None without a reflex delay
        self.pin = conserved_pin(self, pin)
        self.coupling = HillCoupling(self, enabled=coupled)
        # extra inputs from the solution itself, (t, full states, w) -> inputs: a loop
        # closed on some harmonics (`analysis.loop.closed`); None for the open pilot
        self.feedback = None

    # ------------------------------------------------------------------ evaluation
    def _mapped(self, key, fn, N):
        """fn mapped over N instants, called through `Buffered` (no conversion overhead),
        with the model's parameters written once."""
        if key not in self._rhs:
            m = fn.map(N, "thread", self.threads) if self.threads > 1 else fn.map(N, "serial")
            self._rhs[key] = Buffered(m, nonzeros=key[0] == "J")
            self._rhs[key].set(3, np.repeat(self._space.p_full[:, None], N, 1))
        return self._rhs[key]

    def _inputs(self, t, w):
        return self.u_dir[:, None] * (self.amp * np.sin(w * t))[None, :]

    def rates(self, X, t, w):
        """Reduced rates at the time points t of the reduced states X (n x N): the full
        model's (native) rates at the expanded states."""
        sp, N = self._space, t.size
        Xf, U = sp.expand(X), self._inputs(t, w)
        if self.feedback is not None:
            U = U + self.feedback(t, Xf, w)
        if self.delay is not None:   # the delayed signals from the samples' harmonics
            U = self.delay.inputs(t, Xf, U, w)
        F = self._mapped(("f", N), sp.rates, N)(t[None, :], Xf, U, None)[0]
        return F[sp.rows]

    def resolvent(self, s, r):
        """(s I - A)^-1 r of the linearised equations (with the delay, its delayed form)."""
        if self.delay is not None:
            return self.delay.resolvent(s, r)
        return self.split.resolvent_apply(s, r)

    def jacobian_fn(self):
        """(t, x, u, p) -> (df/dx, df/du) of the model: native code (`analysis.native`),
        else CasADi's VM."""
        return model_jacobian(self.eq)

    # ----------------------------------------------------------------- the solver
    def linear_harmonic(self, w):
        """First harmonic of the linearised periodic response (reduced states)."""
        return self.resolvent(1j * w, self.b * self.amp / 2j)

    def _update(self, R, Fk0, X, w, H, target):
        """Newton step (equilibrium Jacobian) for harmonics 1..H and the pinned mean."""
        n = self.n
        d = np.zeros((n, X.shape[1] // 2 + 1), complex)
        s = 1j * w * np.arange(1, H + 1)
        d[:, 1:H + 1] = self.resolvent(s, -R[:, 1:H + 1])
        # the mean: A d0 = -F_0 and W^T x(0) on target, with x(0) after the harmonic update
        x0_new = X[:, 0] + 2 * np.real(d[:, 1:H + 1].sum(axis=1))
        gap = target - self.W.T @ x0_new
        d[:, 0] = self.M0_pinv @ np.concatenate([-Fk0.real, gap])
        dX = np.fft.irfft(d * X.shape[1], n=X.shape[1], axis=1)
        return self.coupling.step(dX)

    def solve(self, freq, start=None, options: HarmonicBalanceOptions | None = None,
              **changes) -> PeriodicSolution:
        """Periodic response at one frequency.

        N starts at `n_points` and grows while the top retained harmonics hold more than
        `harmonic_tol` of the first; the rates are sampled at M N instants (`_residual`),
        M doubling while a step of the equations sampled at 2 M N instants would move the
        output's first harmonic by more than `alias_tol` of it (`aliasing`).

        Parameters
        ----------
        freq : float
            Excitation frequency (Hz).
        start : ndarray, optional
            Reduced states on one period (n x N); default the linearised solution.
        options : HarmonicBalanceOptions, optional
            Tolerances, harmonic counts, output grid, drift-pin march, oversampling
            (default `HarmonicBalanceOptions()`).
        **changes
            Fields of `options` to replace, e.g. ``tol=1e-10``.

        Returns
        -------
        PeriodicSolution
            The orbit, its output grid and the diagnostics.

        Examples
        --------
        >>> from pilotbdft.analysis.steady.marching import SteadyStateProblem
        >>> from pilotbdft.pilot.assembly import build_pilot_model
        >>> pm = build_pilot_model(with_pilot=False)
        >>> at = SteadyStateProblem.at_rest(pm, 0.1)
        >>> problem = PeriodicProblem(pm.equations(), at.x0, at.pvec, 0.1, output_index=at.stick_index)
        >>> sol = problem.solve(2.0, tol=1e-8)
        >>> sol.converged, sol.theta.size
        (True, 256)
        """
        o = hb_options(options, changes, "PeriodicProblem.solve()")
        tol, max_iter, anderson, harmonic_tol = o.solve_tol, o.max_iter, o.anderson, o.harmonic_tol
        n_max, alias_tol, max_oversample = o.n_max, o.alias_tol, o.max_oversample
        w = 2 * np.pi * float(freq)
        N, M = int(o.n_points), int(o.oversample)
        self.pin.prepare(freq, *o.pin_march)
        X = self._initial(w, N) if start is None else _resample(start, N)
        total, grown, alias = 0, False, 0.0
        while True:
            X, res, its = self._iterate(X, w, N, tol, max_iter, anderson, M,
                                        probe=(max(tol, o.probe_tol), harmonic_tol), grown=grown)
            total += its
            tail, rel, H = _harmonic_tail(X)
            N2 = 2 * int(np.ceil(0.75 * N))            # 1.5 N, even, after a divergence
            if np.isfinite(res) and np.all(np.isfinite(rel)):   # else what the decay asks
                N2 = min(max(2 * (_harmonics_needed(rel, harmonic_tol) + 1), N + 2), 2 * N)
            done = tail <= harmonic_tol and res <= tol
            if done:
                alias = self.aliasing(X, w, N, M) if np.isfinite(alias_tol) else 0.0
                if alias > alias_tol and M < max_oversample:
                    M, grown = 2 * M, True   # the same harmonics, the rates sampled more densely
                    continue
            if done or N2 > n_max:
                break
            # more harmonics: continue from this solution, or restart if it diverged
            X = _resample(X, N2) if np.isfinite(res) else self._initial(w, N2)
            N, grown = N2, True
        converged = bool(res <= tol and tail <= max(harmonic_tol, 10 * tol) and alias <= alias_tol)
        if not np.all(np.isfinite(X)):
            X = self._initial(w, N)   # report the linear solution, flagged not converged
        # stability of a converged orbit only (a diverged iterate can overflow the monodromy)
        mult = (self.floquet(X, w, o.floquet_points)
                if (o.floquet_points and converged and self.delay is None) else None)
        flag = _flag(converged, mult)
        tau, theta = _output_grid(X[self.out], o.cycles, o.points_per_cycle)
        x0 = self.x_eq.copy()
        x0[self.idx] = X[:, 0]
        if self.reduction is not None:
            x0 = self.reduction.expand_state(x0, self.pvec)
        return PeriodicSolution(float(freq), tau, theta, 0, converged, float(res), x0, total,
                                H, int(np.sum(rel > harmonic_tol)), mult, flag,
                                bool(self.pin.exact), M, X)

    def continued(self, freq, carry, N):
        """The start at `freq` (Hz, N samples) from `carry` = (Hz, states, M) of a converged
        orbit nearby (None: the linearised solution): the linearised solution plus the
        carry's nonlinear correction, its harmonic k turned with the linearised first
        harmonic (`periodic_samples.follow_first_harmonic`; pilot, 5 m/s^2, 20
        frequencies: the start's largest error 3-10x smaller near the resonance than the
        correction carried unchanged)."""
        w = 2 * np.pi * float(freq)
        start = self._initial(w, N)
        if carry is None:
            return start
        f0, states = carry[:2]
        w0 = 2 * np.pi * float(f0)
        corr = _resample(states - self._initial(w0, states.shape[1]), N)
        a0, a1 = self.linear_harmonic(w0), self.linear_harmonic(w)
        moved = _follow(corr, np.vdot(a0, a1) / max(np.vdot(a0, a0).real, 1e-300))
        return start + (moved if np.all(np.isfinite(moved)) else corr)

    def _initial(self, w, N):
        t = np.arange(N) / N
        X1 = self.linear_harmonic(w)
        return self.x_eq[self.idx, None] + 2 * np.real(X1[:, None] * np.exp(2j * np.pi * t)[None, :])

    def _residual(self, X, w, N, M=1):
        """The harmonic-balance residual of the samples X (n x N) with the rates sampled at
        M N instants: their harmonics above N/2 alias into the solved ones otherwise, and
        a rate with a kink (an activation at its clip) has harmonics that decay only
        algebraically (`aliasing` chooses M)."""
        t = np.arange(M * N) / (M * N) / (w / (2 * np.pi))
        F = self.rates(_upsample(X, M), t, w)
        Fk = (np.fft.rfft(F, axis=1) / (M * N))[:, :N // 2 + 1]
        Xk = np.fft.rfft(X, axis=1) / N
        H = N // 2 - 1
        R = 1j * w * np.arange(Xk.shape[1])[None, :] * Xk - Fk
        R[:, H + 1:] = 0.0
        scale = w * max(np.max(np.abs(Xk[:, 1])), 1e-300)
        return R, Fk[:, 0], Xk, H, float(np.max(np.abs(R[:, :H + 1])) / scale)

    def aliasing(self, X, w, N, M):
        """The share of the output's first harmonic by which a step of the equations with the
        rates sampled at 2 M N instants would move the samples X (n x N): what sampling them
        at M N instants costs. The base step on the first harmonic alone, (jw I - A)^-1
        applied to its residual (on the pilot within 0.5-2.2x of the coupled step on every
        harmonic, at a third of its cost: 0.25 against 0.84 ms per frequency)."""
        R, _, Xk, _, _ = self._residual(X, w, N, 2 * M)
        d1 = self.resolvent(np.array([1j * w]), -R[:, 1:2])[self.out, 0]
        return float(abs(d1) / max(abs(Xk[self.out, 1]), 1e-300))

    def _iterate(self, X, w, N, tol, max_iter, m, M=1, probe=None, grown=False):
        """Fixed-point iteration X <- X + P^-1(-R(X)) with Anderson mixing of depth m.
        `probe` = (residual, harmonic_tol): once the residual first falls below that level,
        return early if the top harmonics hold more than harmonic_tol (more are needed).
        `grown`: a run after one at fewer harmonics (`HillCoupling.start`). `M`: the rates'
        oversampling (`_residual`)."""
        G_hist, D_hist = [], []
        res = last = np.inf
        prev = None
        self.coupling.start(N, w, grown)
        for it in range(1, max_iter + 1):
            last, (R, F0, Xk, H, res) = res, self._residual(X, w, N, M)
            if res <= tol:
                return X, res, it
            if probe is not None and res <= probe[0]:
                if _harmonic_tail(X)[0] > probe[1]:
                    return X, res, it
                probe = None
            if self.coupling.wanted(res, last):
                if not res <= last:   # from the better iterate, with a new mixing history
                    if prev is None:   # a NaN first residual: nothing better to go back to
                        return X, np.inf, it
                    X, (R, F0, Xk, H, res) = prev
                self.coupling.prepare(X, w)
                G_hist, D_hist = [], []
            if not np.isfinite(res) or res > 1e3:   # diverging (too few harmonics?)
                return X, np.inf, it
            prev = X, (R, F0, Xk, H, res)
            target = self.pin.target(X[:, 0], Xk[:, 1], w)
            dX = self._update(R, F0, X, w, H, target)
            g, dvec = (X + dX).ravel(), dX.ravel()
            if m and G_hist:
                dG = np.array(G_hist[-m:])
                dD = np.array(D_hist[-m:])
                dG, dD = np.diff(np.vstack([dG, g]), axis=0), np.diff(np.vstack([dD, dvec]), axis=0)
                gamma = np.linalg.lstsq(dD.T, dvec, rcond=None)[0]
                g_new = g - gamma @ dG
            else:
                g_new = g
            G_hist, D_hist = (G_hist + [g])[-(m + 1):], (D_hist + [dvec])[-(m + 1):]
            X = g_new.reshape(X.shape)
        R, F0, Xk, H, res = self._residual(X, w, N, M)
        return X, res, max_iter

    # ----------------------------------------------------------------- stability
    def floquet(self, X, w, points=8):
        """Floquet multipliers of the dynamic modes: monodromy of dx' = J(t) dx (exact
        Jacobian on the orbit) projected on the non-zero modes of A, exponential midpoint
        rule on `points` steps centred at tau = j / points (exact for constant J; the
        monodromy from tau = -1 / (2 points) has the multipliers of the one from 0)."""
        T = 2 * np.pi / w
        G = self.modal_rows(X, w, points) @ self.modes[0]
        Phi = np.eye(G.shape[1])
        for E in sla.expm(G * (T / points)):    # (one call for the stack of steps)
            Phi = E @ Phi
        return np.linalg.eigvals(Phi)

    def modal_rows(self, X, w, points):
        """L J(t_j) P_idx at tau_j = j / points of the orbit X (n x N): the Jacobian of the
        solved rates on the feedback states (`_full_jacobians`), its rows on the dynamic
        modes of A (L: zero on the conserved directions; points x r x n). The Floquet step
        (with the modes' real basis V on the right: L J V) and the coupled step (L J - A_r L)
        share it."""
        tau = np.arange(points) / points
        t = tau / (w / (2 * np.pi))
        Xk = np.fft.rfft(X, axis=1) / X.shape[1]
        Xm, U = _trig_eval(Xk, tau), self._inputs(t, w)
        if self.delay is not None:   # the Jacobian at the delayed inputs of the orbit
            then = _trig_eval(Xk, tau - self.delay.tau * w / (2 * np.pi))
            U = self.delay.at(t, self._space.expand(Xm), self._space.expand(then), U)
        return (self.modes[1] @ self._full_jacobians(t, Xm, U)) @ self._space.P_idx

    def _full_jacobians(self, t, X, U):
        """d(solved rates)/d(full state) at the instants t (N x n x nx): the full model's
        Jacobian (native once compiled, see jacobian_fn); J_r = J P_idx."""
        sp, N = self._space, t.size
        jac = model_jacobian(sp.base)
        nz = self._mapped(("J", N, jac.class_name()), jac, N)(t[None, :], sp.expand(X), U,
                                                              None)[0]
        sel, pos, col = self._scatter(jac)
        J = np.zeros((N, sp.rows.size, sp.base.nx))
        J[:, pos, col] = nz[:N * jac.nnz_out(0)].reshape(N, -1)[:, sel]
        return J

    def _scatter(self, jac):
        """Where the solved rows sit among the nonzeros of jac's df/dx: their indices, row
        positions among the solved rows, columns."""
        if "scatter" not in self._rhs:
            r, c = (np.array(v, int) for v in jac.sparsity_out(0).get_triplet())
            where = np.full(self._space.base.nx, -1)
            where[self._space.rows] = np.arange(self._space.rows.size)
            sel = np.nonzero(where[r] >= 0)[0]
            self._rhs["scatter"] = (sel, where[r[sel]], c[sel])
        return self._rhs["scatter"]
