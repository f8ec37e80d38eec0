"""Periodic steady state solved directly: harmonic balance with alternating frequency-time
evaluation (AFT).

The response to a(t) = A sin(2 pi f t) is sought as x(t) = X_0 + sum_k 2 Re(X_k e^{jk w t}),
k <= H, sampled at N = 2 H + 2 points of one period. Each iteration evaluates the generated
right-hand side at the N points (one mapped CasADi call), transforms it (FFT) and corrects
every harmonic by a Newton step whose Jacobian is that of the static equilibrium,

    X_k <- X_k + (jkw I - A)^-1 (F_k - jkw X_k),

accelerated by Anderson mixing. (jkw I - A)^-1 comes from the modal split of A (done once
per setting): distinct non-zero eigenvalues, plus a nilpotent zero cluster (index <= 2)
that the model's redundant states (quaternion norms, muscle path vectors, joint rotations
tied to body attitudes) bring. Those states carry exact conservation laws, so the periodic
orbits form a family; the one time marching reaches from the equilibrium keeps the
conserved quantities of the equilibrium. The mean harmonic is therefore pinned: W^T x(0) =
W^T x_eq + dn, with W the left null space of A and dn the drift of W^T x during the
transient (second order in the amplitude, from the modal transient and second derivatives
of f; without it the gains are off by about 6e-6 at 1 m/s^2 on the pilot, with it 4e-8).
States that feed back into no rate (work integrals, body positions) are left out, and
by default the linear invariants are eliminated first (`bondgraph.reduction`: on the pilot
40 of them, 104 -> 64 states, 79 -> 48 that feed back), so only the nonlinear ones need
pinning. The second-order drift is exact to second order only; at 5 m/s^2 on the pilot
the higher orders cost ~2e-3 in the gain (with the conserved values of the marched orbit
the solver agrees with marching to 1e-8). `pin_cycles` takes the conserved values from a
short march instead, leaving the formula only the transient that remains after it.

N starts at `n_points` and doubles while the highest retained harmonics still hold more than
`harmonic_tol` of the first (coefficient decay). Stability: Floquet multipliers of the
dynamic modes, from the monodromy matrix of the variational equation over one period
(exponential midpoint rule with the Jacobian at `floquet_points` instants, projected on the
non-zero modes of A; the conserved directions have multiplier 1 and are not listed).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..bondgraph.reduction import reduce_states
from .linear import (ModalSplit, _feedback_states, input_direction, jacobian_function,
                     linearize, modal_split)

__all__ = ["PIN_DECAY", "PeriodicSolution", "PeriodicProblem", "periodic_sweep", "periodic_steady_states",
           "reduction_for"]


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
    states: np.ndarray = field(repr=False, default=None)   # reduced states on one period

    @property
    def stable(self) -> bool:
        """All dynamic Floquet multipliers inside the unit circle (None if not computed)."""
        if self.floquet is None:
            return None
        return bool(np.max(np.abs(self.floquet), initial=0.0) < 1.0)


def reduction_for(eq, pvec, x_eq):
    """The model's linear-invariant reduction (`bondgraph.reduction`), found once per
    Equations object and kept on it while its relations hold at the parameters pvec."""
    red = getattr(eq, "_linear_reduction", None)
    if red is None or not red.invariants.holds(eq, pvec, x_eq):
        red = reduce_states(eq, pvec, x_eq)
        try:
            eq._linear_reduction = red
        except AttributeError:   # a frozen or slotted stand-in: recompute next time
            pass
    return red


class PeriodicProblem:
    """Harmonic balance for one setting (model, equilibrium, parameters, amplitude).
    `reduce`: solve on the equations with their linear invariants eliminated (unless that
    would eliminate the output state; the solution's x_final is the full state either
    way, `states` the reduced ones)."""

    def __init__(self, eq, x_eq, pvec, amplitude, axis="lateral", output_index=None,
                 threads=None, pin_second_order=True, reduce=True):
        out = 0 if output_index is None else int(output_index)
        self.full_eq, self.reduction = eq, None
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
        self.idx = _feedback_states(eq)
        self._pin_from = None
        hit = np.nonzero(self.idx == out)[0]
        if hit.size == 0:
            raise ValueError(f"output state {out} feeds back into no rate; nothing to solve")
        self.out = int(hit[0])
        A, B = linearize(eq, self.x_eq, self.pvec)
        self.A = A[np.ix_(self.idx, self.idx)]
        self.b = B[self.idx] @ self.u_dir
        self.split: ModalSplit = modal_split(self.A)
        n = self.idx.size
        W = self.split.left_null
        self.W = W
        self.M0_pinv = np.linalg.pinv(np.vstack([self.A, W.T]), rcond=1e-10)
        self.threads = threads or 2
        self._rhs = {}
        self._f = eq.function()
        self.n = n
        self._pin = self._second_order_tables() if (pin_second_order and W.shape[1]) else None

    # ------------------------------------------------------------------ evaluation
    def _rhs_map(self, N):
        if N not in self._rhs:
            self._rhs[N] = self._f.map(N, "thread", self.threads)
        return self._rhs[N]

    def _full(self, X):
        Xf = np.repeat(self.x_eq[:, None], X.shape[1], 1)
        Xf[self.idx] = X
        return Xf

    def _inputs(self, t, w):
        return self.u_dir[:, None] * (self.amp * np.sin(w * t))[None, :]

    def rates(self, X, t, w):
        """Reduced rates at the time points t of the reduced states X (n x N)."""
        N = t.size
        F = self._rhs_map(N)(t[None, :], self._full(X), self._inputs(t, w),
                             np.repeat(self.pvec[:, None], N, 1))
        return np.array(F)[self.idx]

    def jacobian_fn(self):
        """(t, x, u, p) -> (df/dx, df/du) of the model (built once per model)."""
        return jacobian_function(self.eq)

    # --------------------------------------------------------- second-order pinning
    def _second_order_tables(self):
        """K_i = W^T f_xx[v_i, .] and S_i = W^T f_xu[v_i, d] for the dynamic modes v_i
        at the equilibrium, by central differences of the exact Jacobian (h^2 ~ 1e-10)."""
        sp, J = self.split, self.jacobian_fn()
        u0 = np.zeros(self.eq.u.numel())
        V = sp.right
        K, S = [], []
        scale = max(1e-3, float(np.max(np.abs(self.x_eq[self.idx]))))
        for i in range(V.shape[1]):
            dJ, dB = 0j, 0j
            for part, unit in ((V[:, i].real, 1.0), (V[:, i].imag, 1j)):
                nrm = np.max(np.abs(part))
                if nrm == 0:
                    continue
                h = 1e-5 * scale / nrm
                xp, xm = self.x_eq.copy(), self.x_eq.copy()
                xp[self.idx] += h * part
                xm[self.idx] -= h * part
                Jp, Bp = (np.array(m) for m in J(0.0, xp, u0, self.pvec))
                Jm, Bm = (np.array(m) for m in J(0.0, xm, u0, self.pvec))
                dJ = dJ + unit * (Jp - Jm)[np.ix_(self.idx, self.idx)] / (2 * h)
                dB = dB + unit * ((Bp - Bm)[self.idx] @ self.u_dir) / (2 * h)
            K.append(self.W.T @ dJ)
            S.append(self.W.T @ dB)
        K, S = np.array(K), np.array(S)
        lam = sp.eigvals
        KV = np.einsum("imn,nj->mij", K, V)                          # W^T f_xx[v_i, v_j]
        return K, S, KV * (-1.0 / (lam[:, None] + lam[None, :]))

    def pin_offset(self, X1, x_start, w, x_from=None):
        """dn: drift of W^T x over the transient from x_from (default the equilibrium; a
        state at t = 0 of some period) to the orbit whose first harmonic is X1 and state
        at t = 0 is x_start (second order in the transient and the response)."""
        if self._pin is None:
            return np.zeros(self.W.shape[1])
        K, S, KVG = self._pin
        lam, Wl = self.split.eigvals, self.split.left
        x_from = self.x_eq[self.idx] if x_from is None else x_from
        beta = Wl.conj().T @ (x_from - x_start)                  # transient, modal
        U1 = self.amp / 2j
        dn = 0j
        for k, Xk, Uk in ((1, X1, U1), (-1, X1.conj(), np.conj(U1))):
            g = -1.0 / (lam + 1j * k * w)
            dn = dn + ((beta * g) @ K.reshape(K.shape[0], -1)).reshape(K.shape[1:]) @ Xk \
                + (S.T @ (beta * g)) * Uk
        dn = dn + 0.5 * (KVG.reshape(KVG.shape[0], -1) @ np.outer(beta, beta).ravel())
        return dn.real

    # ----------------------------------------------------------------- the solver
    def linear_harmonic(self, w):
        """First harmonic of the linearised periodic response (reduced states)."""
        return self.split.resolvent_apply(1j * w, self.b * self.amp / 2j)

    def _update(self, R, Fk0, X, w, H, target):
        """Newton step (equilibrium Jacobian) for harmonics 1..H and the pinned mean."""
        n = self.n
        d = np.zeros((n, X.shape[1] // 2 + 1), complex)
        s = 1j * w * np.arange(1, H + 1)
        d[:, 1:H + 1] = self.split.resolvent_apply(s, -R[:, 1:H + 1])
        # the mean: A d0 = -F_0 and W^T x(0) on target, with x(0) after the harmonic update
        x0_new = X[:, 0] + 2 * np.real(d[:, 1:H + 1].sum(axis=1))
        gap = target - self.W.T @ x0_new
        d[:, 0] = self.M0_pinv @ np.concatenate([-Fk0.real, gap])
        return np.fft.irfft(d * X.shape[1], n=X.shape[1], axis=1)

    def solve(self, freq, start=None, tol=1e-9, max_iter=80, n_points=16, n_max=256,
              harmonic_tol=1e-4, anderson=15, cycles=4, points_per_cycle=64,
              floquet_points=8, pin_cycles=0, pin_seconds=0.0, pin_decay=0.0, pin_rtol=1e-5):
        """Periodic response at `freq` (Hz). `start`: a reduced state array on one period
        (n x N); default the linearised solution. N starts at `n_points` and doubles while
        the upper half of the retained harmonics holds more than `harmonic_tol` of the
        first. (On the pilot at 1 m/s^2, dropping every harmonic above the 3rd changed the
        gain by < 1e-7 and the phase by < 2e-5 deg against 7 harmonics: the default 1e-4
        is far inside the 1e-4 gain goal. Starting at 8 points cost more iterations in all,
        22 against 15 per frequency, as the 2nd and 3rd harmonics exceed 1e-4.)
        `pin_cycles` > 0: the conserved quantities are taken from the state reached by
        marching that many periods from the equilibrium (CVODES, rtol `pin_rtol`) instead
        of the equilibrium, so the second-order drift formula only has to bridge the
        transient left after them (the nonlinear invariants are exact along the march);
        `pin_seconds` > 0: at least that long (the transient decays in time, not cycles);
        `pin_decay` > 0: at least as long as the slowest dynamic mode of A takes to decay
        by that factor (the drift formula's error shrinks with the transient it bridges).
        (Pilot, 5 m/s^2, 2 Hz, 3 periods: rtol 1e-5 moved the gain by 1e-6 against 1e-7,
        at 2/3 of the cost; the pin error itself was 1.6e-5, from 2.0e-3 without a march.)"""
        w = 2 * np.pi * float(freq)
        N = int(n_points)
        if pin_decay and self.split.eigvals.size:
            slowest = float(np.min(-self.split.eigvals.real))
            pin_seconds = max(pin_seconds, np.log(1.0 / pin_decay) / max(slowest, 1e-12))
        pin_cycles = max(int(pin_cycles), int(np.ceil(float(pin_seconds) * float(freq))))
        self._pin_from = self.marched_state(freq, pin_cycles, pin_rtol) if pin_cycles else None
        X = self._initial(w, N) if start is None else _resample(start, N)
        total = 0
        while True:
            X, res, its = self._iterate(X, w, N, tol, max_iter, anderson)
            total += its
            Xk = np.fft.rfft(X, axis=1) / N
            H = N // 2 - 1
            amp = np.linalg.norm(Xk[:, 1:H + 1], axis=0)
            rel = amp / max(amp[0], 1e-300)
            tail = float(np.max(rel[max(1, H - 3):]))
            if (tail <= harmonic_tol and res <= tol) or 2 * N > n_max:
                break
            # more harmonics: continue from this solution, or restart if it diverged
            X = _resample(X, 2 * N) if np.isfinite(res) else self._initial(w, 2 * N)
            N *= 2
        converged = bool(res <= tol and tail <= max(harmonic_tol, 10 * tol))
        if not np.all(np.isfinite(X)):
            X = self._initial(w, N)   # report the linear solution, flagged not converged
        mult = self.floquet(X, w, floquet_points) if floquet_points else None
        flag = _flag(converged, mult)
        tau, theta = _output_grid(X[self.out], cycles, points_per_cycle)
        x0 = self.x_eq.copy()
        x0[self.idx] = X[:, 0]
        if self.reduction is not None:
            x0 = self.reduction.expand_state(x0, self.pvec)
        return PeriodicSolution(float(freq), tau, theta, 0, converged, float(res), x0, total,
                                H, int(np.sum(rel > harmonic_tol)), mult, flag, X)

    def marched_state(self, freq, cycles, rtol=1e-7):
        """Feedback states after `cycles` periods marched from the equilibrium (CVODES on
        the deviation from it scaled by the amplitude, as in `compiled.cycle_integrator`;
        one integrator per tolerance, time scaled by the number of periods)."""
        key = ("march", float(rtol))
        if key not in self._rhs:
            s_, eta = ca.MX.sym("s"), ca.MX.sym("eta", self.eq.nx)
            pf = ca.MX.sym("pf", self.pvec.size + 2)          # p, frequency, periods
            freq_s, k = pf[-2], pf[-1]
            amp = max(abs(self.amp), 1e-300)
            tau = k * s_                                       # time in periods
            u = ca.DM(self.u_dir) * self.amp * ca.sin(2 * ca.pi * tau)
            x = ca.DM(self.x_eq) + amp * eta
            ode = k * self._f(tau / freq_s, x, u, pf[:-2]) / (freq_s * amp)
            self._rhs[key] = ca.integrator("march", "cvodes", {"x": eta, "p": pf, "t": s_,
                                                               "ode": ode}, 0.0, 1.0,
                                           {"abstol": rtol * 1e-2, "reltol": rtol,
                                            "max_num_steps": 200000})
        out = self._rhs[key](x0=np.zeros(self.eq.nx),
                             p=np.concatenate([self.pvec, [float(freq), float(cycles)]]))
        x = self.x_eq + abs(self.amp) * np.array(out["xf"]).ravel()
        return x[self.idx]

    def _initial(self, w, N):
        t = np.arange(N) / N
        X1 = self.linear_harmonic(w)
        return self.x_eq[self.idx, None] + 2 * np.real(X1[:, None] * np.exp(2j * np.pi * t)[None, :])

    def _residual(self, X, w, N):
        t = np.arange(N) / N / (w / (2 * np.pi))
        F = self.rates(X, t, w)
        Fk, Xk = np.fft.rfft(F, axis=1) / N, np.fft.rfft(X, axis=1) / N
        H = N // 2 - 1
        R = 1j * w * np.arange(Xk.shape[1])[None, :] * Xk - Fk
        R[:, H + 1:] = 0.0
        scale = w * max(np.max(np.abs(Xk[:, 1])), 1e-300)
        return R, Fk[:, 0], Xk, H, float(np.max(np.abs(R[:, :H + 1])) / scale)

    def _iterate(self, X, w, N, tol, max_iter, m):
        """Fixed-point iteration X <- X + P^-1(-R(X)) with Anderson mixing of depth m."""
        G_hist, D_hist = [], []
        res = np.inf
        for it in range(1, max_iter + 1):
            R, F0, Xk, H, res = self._residual(X, w, N)
            if res <= tol:
                return X, res, it
            if not np.isfinite(res) or res > 1e3:   # diverging (too few harmonics?)
                return X, np.inf, it
            x0_guess = X[:, 0]
            x_from = self._pin_from
            target = self.W.T @ (self.x_eq[self.idx] if x_from is None else x_from) \
                + self.pin_offset(Xk[:, 1], x0_guess, w, x_from)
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
            G_hist.append(g)
            D_hist.append(dvec)
            G_hist, D_hist = G_hist[-(m + 1):], D_hist[-(m + 1):]
            X = g_new.reshape(X.shape)
        R, F0, Xk, H, res = self._residual(X, w, N)
        return X, res, max_iter

    # ----------------------------------------------------------------- stability
    def floquet(self, X, w, points=8):
        """Floquet multipliers of the dynamic modes: monodromy of dx' = J(t) dx (exact
        Jacobian on the orbit) projected on the non-zero modes of A, exponential midpoint
        rule on `points` steps (exact for constant J)."""
        N = X.shape[1]
        T = 2 * np.pi / w
        tm = (np.arange(points) + 0.5) / points
        Xm = _trig_eval(np.fft.rfft(X, axis=1) / N, tm)
        V, Wl = self.split.right, self.split.left
        key = ("J", points)
        if key not in self._rhs:   # one mapped call for all instants
            self._rhs[key] = self.jacobian_fn().map(points, "thread", self.threads)
        Xf = self._full(Xm)
        U = self.u_dir[:, None] * (self.amp * np.sin(2 * np.pi * tm))[None, :]
        Jall = np.array(self._rhs[key](tm[None, :] * T, Xf, U,
                                       np.repeat(self.pvec[:, None], points, 1))[0])
        nx = self.eq.nx
        Phi = np.eye(V.shape[1], dtype=complex)
        for j in range(points):
            Jj = Jall[:, j * nx:(j + 1) * nx][np.ix_(self.idx, self.idx)]
            Phi = sla.expm(Wl.conj().T @ Jj @ V * (T / points)) @ Phi
        return np.linalg.eigvals(Phi)


def _flag(converged, mult):
    if not converged:
        return "not converged"
    if mult is None or mult.size == 0:
        return ""
    big = mult[np.abs(mult) >= 1.0]
    if big.size == 0:
        return ""
    if np.any((np.abs(big.imag) < 1e-6) & (big.real < 0)):
        return "period-doubling"
    return "unstable"


def _trig_eval(Xk, tau):
    """Trigonometric interpolation of rfft coefficients (/N) at cycle times tau."""
    N2 = Xk.shape[1]
    c = Xk.copy()
    c[:, 1:] *= 2
    if N2 > 1:   # drop the Nyquist bin (never solved for)
        c[:, -1] = 0.0
    return np.real(c @ np.exp(2j * np.pi * np.outer(np.arange(N2), tau)))


def _resample(X, N):
    Xk = np.fft.rfft(X, axis=1) / X.shape[1]
    return _trig_eval(Xk, np.arange(N) / N)


def _output_grid(y, cycles, n):
    """The output over `cycles` periods at tau = 1/n, ..., cycles (SteadyState's grid)."""
    tau = np.arange(1, cycles * n + 1) / n
    yk = np.fft.rfft(y[None, :], axis=1) / y.size
    return tau, _trig_eval(yk, tau % 1.0)[0]


def periodic_sweep(problem: PeriodicProblem, freqs, on_done=None, progress=None, **opts):
    """Solve every frequency in ascending order, each started from its linearised solution
    plus the nonlinear correction found at the previous frequency (continuation);
    returns {freq: PeriodicSolution}."""
    done, corr = {}, None
    for f in sorted(float(x) for x in freqs):
        w = 2 * np.pi * f
        N = int(opts.get("n_points", 16))
        start = problem._initial(w, N)
        if corr is not None:
            start = start + _resample(corr, N)
        sol = problem.solve(f, start=start, **opts)
        if sol.converged:
            corr = sol.states - problem._initial(w, sol.states.shape[1])
        done[f] = sol
        if on_done:
            on_done(sol)
        if progress is not None:
            progress.update(1)
    return done


# The conserved quantities are pinned after a march over which the slowest mode decays by
# this factor: the accuracy goal (1e-4 in gain, 0.01 deg) needs it at 5 m/s^2 (benchmarks/
# periodic.py: 1.4e-5 and 2.4e-3 deg with it, 2.2e-3 and 0.32 deg without; 1 m/s^2: 1.7e-6).
PIN_DECAY = 1e-2


def periodic_steady_states(ci, x0, pvec, freqs, amplitude, stick_index, tol=1e-3,
                           max_cycles=400, on_done=None, progress=None, batch=None, check=None,
                           threads=None, **hb_options):
    """Drop-in for `bdft.steady_states` (same arguments and result type): harmonic balance
    from the equilibrium x0 at every frequency; a frequency it flags (not converged,
    unstable or period-doubling orbit) is confirmed by time marching with the cycle
    integrator `ci`, whose result then stands. Results carry ci's output grid
    (ci.cycles periods of ci.points_per_cycle points), so fits and spectra are unchanged."""
    from .bdft import steady_states
    prob = PeriodicProblem(ci.eq, x0, pvec, amplitude, axis=ci.axis, output_index=stick_index,
                           threads=threads)
    opts = dict(cycles=ci.cycles, points_per_cycle=ci.points_per_cycle, pin_decay=PIN_DECAY)
    opts.update(hb_options)
    done, flagged = {}, []

    def keep(sol):
        if check is not None:
            check()
        if sol.flag:
            flagged.append(sol.freq)
            return
        done[sol.freq] = sol
        if on_done:
            on_done(sol)
        if progress is not None:
            progress.update(1)
    periodic_sweep(prob, freqs, on_done=keep, **opts)
    if flagged:
        done.update(steady_states(ci, x0, pvec, flagged, amplitude, stick_index, tol, max_cycles,
                                  threads, on_done=on_done, progress=progress, batch=batch,
                                  check=check))
    return done
