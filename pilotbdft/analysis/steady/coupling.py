"""The harmonic-balance Newton step with the orbit's Jacobian on the dynamic modes, in
Woodbury form.

The base step of `periodic.PeriodicProblem` solves, harmonic by harmonic, with the
equilibrium's Jacobian A: d = P0 b, P0 = blockdiag((jkw I - A)^-1) with the pinned mean.
The discrete Newton step of the AFT residual uses the orbit's Jacobian J(t_i) at the N
sample instants instead, dR = P0^-1 d - D(t) d(t) with D(t_i) = J(t_i) - A, which couples
every harmonic to every other (J(t) = A + J1 e^{jwt} + conj(J1) e^{-jwt} + ...: first
order in the amplitude).

The coupling is kept on the r dynamic (non-zero) modes of A, all of them: D(t) ~ U C(t),
U a real basis of their span, C(t) = L D(t) with L U = I and L zero on the zero cluster.
Measured on the pilot (20 frequencies, the Jacobian taken once per frequency): the
zero cluster's share changes nothing (170 -> 76 iterations at 1 m/s^2 with the 14 dynamic
modes, 75 with all 48 directions; 614 -> 167 and 165 at 5 m/s^2), while dropping any of
the dynamic modes costs (the 6 slow ones alone: 111 and 345; all but the fastest: 92 and
200). A truncated SVD of D in the state coordinates (rank 3 at singular values above 1e-2
of the largest) made it worse than no coupling (200 iterations at 1 m/s^2; two frequencies
not converged at 5 m/s^2): the stiff pivot rows dominate that norm, not the modes that the
resolvent amplifies.
Because U spans an invariant subspace of A, P0 U acts inside it, (s - A)^-1 U =
U (s - A_r)^-1 with A_r = L A U, and the Woodbury identity

    (P0^-1 - U C)^-1 = P0 + P0 U (I - C P0 U)^-1 C P0

needs only r x r blocks: the capacitance I - C P0 U is a dense real matrix of order r N
(14 x 16 = 224 on the pilot), factored once per frequency and harmonic count. A step is
the base step z = P0 b plus Z y with y = (I - C P0 U)^-1 C(t) z(t): two small FFTs and
one triangular solve.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["HillCoupling"]


class HillCoupling:
    """The coupled step for one `PeriodicProblem` (its modal split, pin matrices and
    Jacobian at the sample instants). Per iteration run (`start`): `wanted` says when to
    `prepare` (factor) the step at the current iterate, and `step(z)` maps each base step
    z (n x N) to the coupled one once prepared (before: z itself, so a run starts with the
    base step and couples only when that is slow). `points`: instants of the Jacobian per
    period (interpolated to the N sample instants; 8 gave the same iterations as 16 on
    the pilot at 1 and 5 m/s^2, 4 gave 79 and 277 instead of 76 and 167)."""

    max_order = 1024

    def __init__(self, prob, enabled=True, points=8, slow=0.1, every=2):
        self.prob, self.points, self.slow, self.every = prob, int(points), slow, int(every)
        self.active, self._since, self._cache, self._resolvents = False, 0, {}, {}
        self._w = self.rows = None   # where the step was last prepared, and from what
        self.U, self.L = prob.modes          # real basis of the modes' span; L U = I
        self.rank = self.U.shape[1] if enabled else 0          # coupled directions (0: off)
        if not self.rank:
            return
        U = self.U
        self.A_r = self.L @ prob.A @ U            # A on its dynamic modes (r x r)
        # the pinned mean of P0 (PeriodicProblem._update): d0 = Q1 (-b_0) + Q2 (gap - W^T x0h)
        n = prob.n
        Q1, Q2 = prob.M0_pinv[:, :n], prob.M0_pinv[:, n:]
        self.F, self.E = Q1 @ U, Q2 @ (prob.W.T @ U)
        self.EF, self._AL = np.hstack([self.E, self.F]), self.A_r @ self.L

    # ------------------------------------------------------------------ setup
    def start(self, N, w, grown=False):
        """A new iteration run (frequency w or harmonic count N): the run starts with the
        base step, or, when it continues one at fewer harmonics (`grown`) that prepared
        the step at this w, with the step prepared at N from the Jacobian samples taken
        there (pilot, 5 m/s^2, when runs grew from 16 to 24 points: 2 iterations each
        instead of 3 with a fresh Jacobian; the coarser step itself on the harmonics it
        holds did not help: the new harmonics' residual needs their coupling). The coupling is left out
        while its capacitance would exceed `max_order` (an LU of order 1024 takes ~20 ms;
        the pilot needs at most 14 x 24 = 336)."""
        self._fits = 0 < self.rank * N <= self.max_order
        self.active, self._since = False, self.every
        if grown and self._fits and self._w == w and self.rows is not None:
            self._factor(self.rows, w, N)
        elif not grown:
            self.rows = None

    def wanted(self, res, last):
        """Whether to prepare the step before this iteration's step: when the last step
        (a base step, or a coupled one whose Jacobian has gone stale) cut the residual by
        less than 1/`slow`, at most once every `every` iterations (a preparation costs
        about 3 iterations on the pilot; a fresh coupled step cuts the residual ~100x);
        and at a start whose relative residual is above `slow` itself (off by more than
        that share of the first harmonic's rate; `last` = inf at a start)."""
        self._since += 1
        if not self._fits or res <= self.slow * min(last, 1.0) or self._since < self.every:
            return False
        self._since = 0
        return True

    def prepare(self, X, w):
        """Factor the capacitance for the orbit samples X (n x N) at w (rad/s)."""
        N = X.shape[1]
        self._factor(self.prob.modal_rows(X, w, min(N, self.points)), w, N)

    def _factor(self, rows, w, N):
        """Factor the capacitance from the modal rows L J(t_j) P_idx at M <= N instants:
        K = I - C_i U h(i - j) + C_i E h(-j) + C_i F / N in blocks (i, j) of r x r."""
        r, M = self.rank, rows.shape[0]
        self._w, self.rows = w, rows
        C = rows - self._AL[None]                                        # L D(t): (M, r, n)
        self.C = C = C if M == N else np.tensordot(self._interpolation(N, M), C, axes=1)
        self.G, circulant, lags_one = self._resolvent(w, N)
        K = (C @ self.EF) @ lags_one                      # C_i E h(-j) + C_i F / N
        K -= (C @ self.U) @ circulant                     # C_i U h(i - j)
        K = K.reshape(N * r, N * r)
        K.flat[::N * r + 1] += 1.0
        self._lu = sla.lu_factor(K, overwrite_a=True, check_finite=False)
        self.active = True

    def _interpolation(self, N, M):
        """The trigonometric interpolation from M to N instants (M's Nyquist bin dropped),
        as an N x M matrix."""
        key = ("interpolation", N, M)
        if key not in self._cache:
            self._cache[key] = _resample(np.fft.rfft(np.eye(M), axis=0), N, M)
        return self._cache[key]

    def _resolvent(self, w, N):
        """(s_k - A_r)^-1 for k = 0 .. N/2 (zero at 0 and N/2: not solved) and, from its
        impulse response h on the N instants, the rows [h(i) h(i - 1) ... h(i - N + 1)] of
        the block circulant (N x r x N r) and [h(0) h(-1) ... h(-(N-1))] (r x N r) with N
        blocks I / N below."""
        key = (w, N)
        if key not in self._resolvents:
            r, H = self.rank, N // 2 - 1
            G = np.zeros((N // 2 + 1, r, r), complex)
            s = 1j * w * np.arange(1, H + 1)
            G[1:H + 1] = np.linalg.inv(s[:, None, None] * np.eye(r) - self.A_r[None])
            h = np.fft.irfft(G, n=N, axis=0)
            j = np.arange(N)
            circulant = h[(j[:, None] - j[None, :]) % N].transpose(0, 2, 1, 3).reshape(N, r, N * r)
            lags_one = np.vstack([circulant[0], np.tile(np.eye(r) / N, N)])
            self._resolvents = {key: (G, circulant, lags_one)}   # the last only
        return self._resolvents[key]

    # ------------------------------------------------------------------- step
    def step(self, z):
        """The coupled step from the base step z = P0 b (n x N); z itself until prepared."""
        if not self.active:
            return z
        N = z.shape[1]
        c = (self.C @ z.T[:, :, None])[..., 0]                           # C(t_i) z(t_i)
        y = sla.lu_solve(self._lu, c.ravel(), check_finite=False).reshape(N, self.rank)
        return z + self._apply_p0u(y)

    def _apply_p0u(self, y):
        """P0 U y for y (N x r) on the sample instants: U (h * y)(t) plus the pinned mean."""
        N = y.shape[0]
        hy = np.fft.irfft((self.G @ np.fft.rfft(y, axis=0)[..., None])[..., 0], n=N, axis=0)
        mean = -self.F @ y.sum(axis=0) / N - self.E @ hy[0]
        return self.U @ hy.T + mean[:, None]


def _resample(ck, N, M):
    """Samples at N instants of the signal whose rfft on M instants is ck (rows:
    harmonics; M's Nyquist bin dropped)."""
    c = np.zeros((N // 2 + 1,) + ck.shape[1:], complex)
    k = min(M, N) // 2    # (M > N: the harmonics N cannot hold dropped)
    c[:k] = ck[:k]
    return np.fft.irfft(c, n=N, axis=0) * (N / M)
