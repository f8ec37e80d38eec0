"""Limit cycles of the pilot-vehicle loop by harmonic balance of the closed loop.

The describing function (`analysis.loop.describing`) drives the pilot with a pure sinusoid
and closes the loop on the first harmonic only. In the loop the vehicle also feeds back
the stick's mean and its higher harmonics, and through the clips those move the pilot's
first harmonic by a few per cent; the balance gearing k_A changes slowly with the
amplitude, so the limit-cycle amplitude moves by far more. `pilotbdft rpc --describing
--closed-loop` reports both (docs/rpc.md has the measured case).

Here the pilot's harmonic balance is solved with the loop closed on every harmonic but the
first: its input is the imposed first harmonic A sin(w t) of the lateral specific force
plus k V(j h w) Theta_h for the stick's mean (h = 0) and harmonics h >= 2, where V is the
vehicle's lateral channel and k the gearing factor. A limit cycle at gearing k is then an
(A, w) at which the first harmonic balances too: k N(A, w) V(j w) = 1, solved by Newton's
method on (log A, w). Only the lateral channel is closed (the example vehicle's vertical
channel is zero).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["HarmonicLoop", "LimitCycle", "NewtonOptions", "ClosedLoop", "coupled_run",
           "check_on_coupled", "from_rest"]


@dataclass
class HarmonicLoop:
    """The vehicle closing the loop on the stick's mean and its harmonics h >= 2: the
    extra input of `PeriodicProblem.feedback`.

    Parameters
    ----------
    response : callable
        f (Hz, array) -> the vehicle's lateral channel, complex (m/s^2)/rad.
    gain : float
        Gearing factor k (x the vehicle's nominal gearing).
    stick_index : int
        The stick angle's index in the full state vector.
    theta_trim : float
        The stick angle the vehicle is trimmed at, rad.
    direction : ndarray
        The lateral excitation's input vector (`linear.modal.input_direction`).

    Returns
    -------
    HarmonicLoop
        Called as ``loop(t, X_full, w)``: the inputs (n_inputs x t.size).

    Examples
    --------
    >>> import numpy as np
    >>> loop = HarmonicLoop(lambda f: np.ones_like(f, complex), 2.0, 0, 0.0, np.array([1.0]))
    >>> t = np.arange(8) / 8.0
    >>> X = np.vstack([np.sin(2 * np.pi * t) + 0.1 * np.cos(4 * np.pi * t)])
    >>> [round(float(v), 6) + 0.0 for v in loop(t, X, 2 * np.pi)[0, :3]]   # 2nd harmonic x kV = 2
    [0.2, 0.0, -0.2]
    """
    response: object
    gain: float
    stick_index: int
    theta_trim: float
    direction: np.ndarray

    def __call__(self, t, X, w):
        theta = np.asarray(X[self.stick_index], float) - self.theta_trim
        n = theta.size
        Th = np.fft.rfft(theta) / n
        h = np.arange(Th.size)
        Y = self.gain * np.asarray(self.response(h * w / (2 * np.pi)), complex) * Th
        Y[1] = 0.0                      # the first harmonic is the imposed input
        if n % 2 == 0:
            Y[-1] = 0.0                 # the Nyquist term has no phase to keep
        a = np.fft.irfft(Y * n, n=n)
        return np.asarray(self.direction, float)[:, None] * a[None, :]


@dataclass(frozen=True)
class LimitCycle:
    """A limit cycle of the closed loop at one gearing.

    Parameters
    ----------
    gain : float
        Gearing factor k (x nominal).
    amplitude_mps2 : float
        First-harmonic amplitude of the lateral specific force at the pilot, m/s^2.
    stick_amplitude_rad : float
        First-harmonic amplitude of the stick angle, rad.
    frequency_hz : float
        Frequency, Hz.
    stick_mean_rad : float
        Mean stick angle minus trim, rad.
    converged : bool
        Newton met its tolerance on the first-harmonic balance.

    Returns
    -------
    LimitCycle
        The record.

    Examples
    --------
    >>> LimitCycle(1.8, 8.0, 0.15, 1.47, 0.01, True).converged
    True
    """
    gain: float
    amplitude_mps2: float
    stick_amplitude_rad: float
    frequency_hz: float
    stick_mean_rad: float
    converged: bool


@dataclass(frozen=True)
class NewtonOptions:
    """How `ClosedLoop.limit_cycle` and `ClosedLoop.balance_at` run Newton's method on the
    first-harmonic balance.

    Parameters
    ----------
    tol : float
        Tolerance on |k N V - 1|.
    max_iter : int
        Newton iterations at most (each three closed-loop harmonic balances: the residual
        and its two differences).

    Examples
    --------
    >>> NewtonOptions(tol=1e-8).max_iter
    12
    """
    tol: float = 1e-6
    max_iter: int = 12


def _solve(prob, amplitude, freq, start):
    """One closed-loop harmonic balance of `prob` (its feedback set) at amplitude A (m/s^2)
    and freq (Hz), from the solution `start` if given: (N, solution), N the stick's first
    harmonic per unit A sin(w t), rad/(m/s^2)."""
    prob.amp = float(amplitude)
    sol = prob.solve(float(freq), start=None if start is None else start.states)
    th = np.asarray(sol.theta, float)
    tau = np.asarray(sol.tau, float)
    c = 2.0 * np.mean(th * np.exp(-2j * np.pi * tau))      # th ~ Re(c e^{j 2 pi tau})
    return complex(c / (-1j * amplitude)), sol


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The pilot at its static equilibrium with the vehicle's lateral channel closing the
    loop on the stick's mean and every harmonic but the first, at any gearing: the pilot's
    closed-loop response, its limit cycles and the balance gearing at an amplitude.

    Built once per pilot, point and vehicle; each method takes the gearing factor first,
    then the amplitude and frequency, and builds its own harmonic-balance problem.

    Parameters
    ----------
    pm : PilotModel
        The pilot model (not coupled to the vehicle).
    point : LinearPilot
        Its static equilibrium ``x`` and parameter vector ``p`` (`linear.pilot.linear_pilot`);
        the vehicle is trimmed at its stick angle.
    lateral : callable
        f (Hz, array) -> the vehicle's lateral channel, complex (m/s^2)/rad.

    Examples
    --------
    With a vehicle that feeds back nothing, the response is the pilot's own harmonic balance:

    >>> from types import SimpleNamespace
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.steady.marching import SteadyStateProblem
    >>> pm = build_pilot_model(with_pilot=False)
    >>> at = SteadyStateProblem.at_rest(pm, 0.1)
    >>> open_loop = ClosedLoop(pm, SimpleNamespace(x=at.x0, p=at.pvec), lambda f: 0 * f)
    >>> open_loop.stick_index == at.stick_index
    True
    >>> N, sol = open_loop.response(1.0, 0.1, 2.0)
    >>> bool(sol.converged), abs(N) > 0
    (True, True)
    """
    pm: object
    point: object
    lateral: object

    @property
    def stick_index(self) -> int:
        """The stick angle's index in the pilot's state vector."""
        return self.pm.equations().state_slices[self.pm.stick_state].start

    def harmonic_loop(self, gain) -> HarmonicLoop:
        """The vehicle's feedback at a gearing, trimmed at the point's stick angle.

        Parameters
        ----------
        gain : float
            Gearing factor k (x the vehicle's nominal gearing).

        Returns
        -------
        HarmonicLoop
            The extra input of the pilot's harmonic balance.
        """
        from pilotbdft.analysis.linear.modal import input_direction
        i = self.stick_index
        return HarmonicLoop(self.lateral, float(gain), i, self.point.x[i],
                            input_direction(self.pm.equations()))

    def _problem(self, gain):
        """The pilot's harmonic balance with the loop's feedback at `gain`, built once per
        call of a method (the amplitude is set per solve: it enters only the imposed input)."""
        from pilotbdft.analysis.steady.periodic import PeriodicProblem
        prob = PeriodicProblem(self.pm.equations(), self.point.x, self.point.p, 1.0,
                               output_index=self.stick_index)
        prob.feedback = self.harmonic_loop(gain)
        return prob

    def response(self, gain, amplitude, freq, start=None) -> tuple:
        """The pilot's first-harmonic response with the loop closed on the other harmonics.

        Parameters
        ----------
        gain : float
            Gearing factor k.
        amplitude : float
            First-harmonic amplitude A of the lateral specific force, m/s^2.
        freq : float
            Frequency, Hz.
        start : PeriodicSolution, optional
            A nearby solution to start from.

        Returns
        -------
        tuple
            (N complex rad/(m/s^2): stick first harmonic per unit A sin(w t); the solution).
        """
        return _solve(self._problem(gain), amplitude, freq, start)

    def limit_cycle(self, gain, amplitude, freq, newton=NewtonOptions()) -> LimitCycle:
        """The limit cycle at a gearing, from a starting amplitude and frequency: Newton's
        method on (log A, w) for k N(A, w) V(j w) = 1, the Jacobian by forward differences
        (each evaluation one closed-loop harmonic balance).

        Parameters
        ----------
        gain : float
            Gearing factor k, held.
        amplitude, freq : float
            Starting amplitude (m/s^2) and frequency (Hz), e.g. from the describing function.
        newton : NewtonOptions
            Tolerance and iterations of Newton's method.

        Returns
        -------
        LimitCycle
            The cycle, with ``converged`` False when Newton did not meet ``newton.tol``.
        """
        prob = self._problem(gain)
        loop = prob.feedback

        def residual(z, start):
            N, sol = _solve(prob, np.exp(z[0]), z[1] / (2 * np.pi), start)
            return loop.gain * N * _lateral(loop, z[1] / (2 * np.pi)) - 1.0, N, sol

        z, N, sol, ok = _newton(residual, [np.log(float(amplitude)), 2 * np.pi * float(freq)],
                                newton)
        return _cycle(loop, loop.gain, np.exp(z[0]), z[1], N, sol, ok)

    def balance_at(self, gain, amplitude, freq, newton=NewtonOptions()) -> LimitCycle:
        """The gearing and frequency at which the closed loop sustains an oscillation of a
        named amplitude: Newton's method on (log k, w) for k N(A, w; k) V(j w) = 1, the loop
        closed on every harmonic but the first at the gearing being solved for.

        Parameters
        ----------
        gain : float
            Starting gearing factor (e.g. the describing function's k_A).
        amplitude : float
            First-harmonic amplitude A of the lateral specific force, m/s^2, held.
        freq : float
            Starting frequency, Hz.
        newton : NewtonOptions
            Tolerance and iterations of Newton's method.

        Returns
        -------
        LimitCycle
            ``gain`` is the balance gearing factor at that amplitude (the margin at that
            vibration level), ``converged`` False when Newton did not meet ``newton.tol``.
        """
        from dataclasses import replace
        prob = self._problem(gain)
        loop = prob.feedback

        def residual(z, start):
            prob.feedback = replace(loop, gain=float(np.exp(z[0])))
            N, sol = _solve(prob, amplitude, z[1] / (2 * np.pi), start)
            return np.exp(z[0]) * N * _lateral(loop, z[1] / (2 * np.pi)) - 1.0, N, sol

        z, N, sol, ok = _newton(residual, [np.log(float(gain)), 2 * np.pi * float(freq)], newton)
        return _cycle(loop, np.exp(z[0]), amplitude, z[1], N, sol, ok)


def _cycle(loop, gain, amplitude, w, N, sol, converged) -> LimitCycle:
    """The LimitCycle of a balanced closed loop: gearing, first-harmonic amplitude A of
    the specific force, the stick's (|N| A), frequency and mean of the solution `sol`."""
    th = np.asarray(sol.theta, float)
    return LimitCycle(float(gain), float(amplitude), float(abs(N) * amplitude),
                      float(w / (2 * np.pi)), float(th.mean() - loop.theta_trim), converged)


def _lateral(loop, f):
    """The vehicle's lateral channel at one frequency (Hz), complex."""
    return complex(np.asarray(loop.response(np.array([f])), complex).ravel()[0])


def _newton(residual, z, newton):
    """Newton's method on two real unknowns for one complex equation residual(z, start) =
    (r, N, solution) = 0, the Jacobian by forward differences (steps 1e-4 in the first
    unknown, 1e-4 relative in the second, an angular frequency), each evaluation started
    from the last solution; `newton` a NewtonOptions. Returns (z, N, solution, converged)."""
    z = np.asarray(z, float)
    r, N, sol = residual(z, None)
    for _ in range(newton.max_iter):
        if abs(r) < newton.tol:
            break
        J = np.empty((2, 2))
        for j, step in enumerate((1e-4, 1e-4 * z[1])):
            dz = z.copy()
            dz[j] += step
            d = (residual(dz, sol)[0] - r) / step
            J[:, j] = d.real, d.imag
        z = z - np.linalg.solve(J, [r.real, r.imag])
        r, N, sol = residual(z, sol)
    return z, N, sol, bool(abs(r) < newton.tol)


def _vehicle_state(vehicle, gain, theta, w):
    """The vehicle's state at tau = 0 on the periodic orbit driven by k (theta - trim), from
    the stick's samples over one period (the steady response of each harmonic)."""
    A, B = np.asarray(vehicle.A, float), np.asarray(vehicle.B, float).ravel()
    Th = np.fft.rfft(theta) / theta.size
    I = np.eye(A.shape[0])
    x = np.zeros(A.shape[0])
    for h in range(Th.size - (theta.size % 2 == 0)):
        term = np.linalg.solve(1j * h * w * I - A, B) * gain * Th[h]
        x += term.real if h == 0 else 2.0 * term.real
    return x


def _windows(t, y, f, periods=2):
    """First-harmonic amplitude of y at f (Hz) over consecutive windows of `periods`."""
    win = periods / f
    out = []
    for t0 in np.arange(t[0], t[-1] - win + 1e-9, win):
        s = (t >= t0) & (t < t0 + win)
        M = np.column_stack([np.ones(s.sum()), np.cos(2 * np.pi * f * t[s]), np.sin(2 * np.pi * f * t[s])])
        c, *_ = np.linalg.lstsq(M, y[s], rcond=None)
        out.append(float(np.hypot(c[1], c[2])))
    return np.array(out)


def coupled_run(build, vehicle, gain, point, stick_index, x0, duration):
    """The nonlinear pilot coupled to the vehicle (`loop.coupled.couple_vehicle`), free
    from x0: time, stick minus trim and the lateral specific force at the pilot.

    Parameters
    ----------
    build : callable
        Returns a fresh, not yet generated pilot model.
    vehicle : control.StateSpace
        The vehicle (stick angle -> specific forces, one named specific_force_lateral).
    gain : float
        Gearing factor k.
    point : LinearPilot
        The pilot's static equilibrium ``x`` and parameter vector ``p``.
    stick_index : int
        The stick angle's index in the pilot's state vector.
    x0 : ndarray
        Start: the pilot's state followed by the vehicle's.
    duration : float
        Seconds.

    Returns
    -------
    tuple of ndarray
        (t s, stick minus trim rad, lateral specific force m/s^2), 200 samples per second.

    Examples
    --------
    >>> coupled_run  # doctest: +ELLIPSIS
    <function coupled_run at ...>
    """
    from pilotbdft.analysis.compiled import free_integrator
    from pilotbdft.analysis.loop.coupled import couple_vehicle
    x_eq = point.x
    pm = couple_vehicle(build(), vehicle, gain, x_eq[stick_index])
    eq = pm.equations()
    t = np.linspace(0.0, float(duration), int(200 * duration) + 1)
    X = np.array(free_integrator(eq, t, rtol=1e-8, atol=1e-10)(x0=x0, p=point.p)["xf"])
    X = np.concatenate([np.asarray(x0, float)[:, None], X], axis=1)
    xv = X[eq.state_slices["vehicle.x"]]
    row = list(vehicle.output_labels).index("specific_force_lateral")
    C, D = np.asarray(vehicle.C, float)[row], float(np.asarray(vehicle.D, float)[row, 0])
    theta = X[stick_index] - x_eq[stick_index]
    return t, theta, C @ xv + D * gain * theta


def check_on_coupled(build, vehicle, lc: LimitCycle, sol, point, stick_index, periods=20):
    """The limit cycle's orbit as the start of the coupled time simulation: the lateral
    specific force's first-harmonic amplitude over the last two of `periods` periods,
    relative to the cycle's, and its largest relative spread over the run.

    Parameters
    ----------
    build, vehicle : as in `coupled_run`
    lc : LimitCycle
        The cycle (`ClosedLoop.limit_cycle`).
    sol : PeriodicSolution
        Its closed-loop harmonic balance (`ClosedLoop.response` at the cycle).
    point : LinearPilot
        The pilot's static equilibrium ``x`` and parameter vector ``p``.
    stick_index : int
        The stick angle's index in the pilot's state vector.
    periods : int
        Periods simulated.

    Returns
    -------
    dict
        ``amplitude_end_mps2``, ``relative_change`` (end against the cycle) and
        ``relative_spread`` (largest minus smallest windowed amplitude, over the cycle's).

    Examples
    --------
    >>> check_on_coupled  # doctest: +ELLIPSIS
    <function check_on_coupled at ...>
    """
    tau, th = np.asarray(sol.tau, float), np.asarray(sol.theta, float) - point.x[stick_index]
    one = th[tau < 1.0 - 1e-12]
    w = 2 * np.pi * lc.frequency_hz
    x0 = np.concatenate([sol.x_final, _vehicle_state(vehicle, lc.gain, one, w)])
    t, _, ay = coupled_run(build, vehicle, lc.gain, point, stick_index, x0, periods / lc.frequency_hz)
    amp = _windows(t, ay, lc.frequency_hz)
    return {"periods": int(periods), "amplitude_end_mps2": float(amp[-1]),
            "relative_change": float(amp[-1] / lc.amplitude_mps2 - 1.0),
            "relative_spread": float((amp.max() - amp.min()) / lc.amplitude_mps2)}


def from_rest(build, vehicle, gain, point, stick_index, freq, duration=60.0, kick=0.01):
    """Where the coupled time simulation goes from the equilibrium with the stick displaced
    by `kick` rad: the lateral specific force's first-harmonic amplitude at `freq`, in
    windows of two periods over the last quarter of the run.

    Parameters
    ----------
    build, vehicle, gain : as in `coupled_run`
    point : LinearPilot
        The pilot's static equilibrium ``x`` and parameter vector ``p``.
    stick_index : int
        The stick angle's index in the pilot's state vector.
    freq : float
        Frequency of the windows, Hz (the expected oscillation's).
    duration : float
        Seconds simulated.
    kick : float
        Initial stick displacement, rad.

    Returns
    -------
    dict
        ``duration_s``, ``amplitude_mean_mps2`` and ``relative_spread`` (largest minus
        smallest windowed amplitude over their mean) of the last quarter.

    Examples
    --------
    >>> from_rest  # doctest: +ELLIPSIS
    <function from_rest at ...>
    """
    x0 = np.concatenate([np.asarray(point.x, float), np.zeros(np.asarray(vehicle.A).shape[0])])
    x0[stick_index] += kick
    t, _, ay = coupled_run(build, vehicle, gain, point, stick_index, x0, duration)
    tail = t >= 0.75 * t[-1]
    amp = _windows(t[tail], ay[tail], freq)
    return {"duration_s": float(duration), "kick_rad": float(kick),
            "amplitude_mean_mps2": float(amp.mean()),
            "relative_spread": float((amp.max() - amp.min()) / amp.mean())}
