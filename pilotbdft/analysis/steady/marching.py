"""Biodynamic feedthrough: stick angle over lateral airframe acceleration.

For each excitation frequency f the model is driven by a(t) = A sin(2 pi f t) from its
static equilibrium, integrated chunk by chunk (whole chunks handed to CVODES, all
frequencies of a round batched on threads) until the response is periodic: the transient
still left, extrapolated from how fast the cycle-to-cycle changes shrink between chunks,
is below `tol` of the response's peak-to-peak (period-doubled responses are tested on
cycles two apart). A model with a reflex delay is marched by the method of steps instead
(`delay_march`, one frequency at a time). The first chunk is never analysed. The steady chunk is then least-squares fitted at f
(gain rad/(m/s^2), phase deg, residual, share of power outside f) and Fourier analysed for
the full response spectrum (harmonics and sub-harmonics in steps of f / cycles).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pilotbdft.analysis.equilibrium import EQUILIBRIUM_STEPS, settle
from pilotbdft.analysis.solver_errors import (SolverError, solver_call as _solver_call)   # SolverError: for callers

__all__ = ["HarmonicFit", "fit_harmonic", "spectrum", "SteadyState", "SolverError", "steady_states",
           "SteadyStateProblem", "SweepIO",
           "parse_freqs", "CLEAR_DECAY", "EQUILIBRIUM_STEPS"]


@dataclass
class HarmonicFit:
    """Least-squares fit of a steady response at the excitation frequency."""
    gain: float          # response amplitude at f / excitation amplitude
    phase_deg: float     # phase of the response relative to a(t) = A sin(2 pi f t)
    offset: float        # mean of the response
    residual_rms: float  # RMS of response minus the fitted sinusoid (+ offset)
    outside_share: float # share of the response's AC power not at f


def fit_harmonic(tau, y, amplitude=1.0) -> HarmonicFit:
    """Least-squares fit y ~ c + a cos(2 pi tau) + b sin(2 pi tau), tau in cycles. (No trend
    term: it would not be orthogonal to sub-harmonics.)"""
    tau, y = np.asarray(tau, float), np.asarray(y, float)
    A = np.column_stack([np.ones_like(tau), np.cos(2 * np.pi * tau), np.sin(2 * np.pi * tau)])
    (c, a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ np.array([c, a, b])
    ac_power = np.mean((y - np.mean(y)) ** 2)
    fit_power = 0.5 * (a * a + b * b)
    outside = 0.0 if ac_power <= 0 else float(np.clip(1 - fit_power / ac_power, 0, 1))
    return HarmonicFit(float(np.hypot(a, b) / amplitude), float(np.degrees(np.arctan2(a, b))),
                       float(c), float(np.sqrt(np.mean(resid ** 2))), outside)


def spectrum(y, cycles: int):
    """One-sided amplitude spectrum of a window of `cycles` excitation periods: returns
    (orders, amplitudes) with orders = response frequency / excitation frequency."""
    y = np.asarray(y, float) - np.mean(y)
    n = y.size
    X = np.fft.rfft(y) / n
    amp = 2 * np.abs(X)
    amp[0] = 0.0
    if n % 2 == 0:
        amp[-1] /= 2  # the Nyquist bin of an even window is not mirrored
    return np.arange(amp.size) / cycles, amp


@dataclass
class SteadyState:
    """The periodic steady state of one frequency: stick angle theta over cycle time tau,
    cycles integrated, whether the steady-state test passed and the change left."""
    freq: float
    tau: np.ndarray
    theta: np.ndarray
    cycles_used: int
    converged: bool
    change: float
    x_final: np.ndarray = field(repr=False, default=None)


CLEAR_DECAY = 0.8  # chunk-to-chunk ratio of the changes below which a decay is trusted


def _cycle_changes(theta, n):
    """Largest cycle-to-cycle change within a chunk (step 1) and between cycles two apart
    (step 2, for period-doubled responses), relative to the peak-to-peak."""
    cyc = theta.reshape(-1, n)
    cyc = cyc - cyc.mean(axis=1, keepdims=True)   # a slowly creeping offset is not a transient at f
    scale = max(np.ptp(theta), 1e-300)
    step = lambda s: float(np.max(np.abs(cyc[s:] - cyc[:-s]))) / scale if cyc.shape[0] > s else np.inf
    return np.array([step(1), step(2)])


def _remaining(changes, previous, cycles_per_chunk):
    """Estimated remaining transient from the decay of the changes between two chunks:
    with a per-cycle ratio r, a geometric tail leaves about D r / (1 - r) (Aitken-style).
    Chunk maxima are robust to beating between the transient and the forcing; comparing
    only two cycles would miss a slow transient at the forcing frequency. A change that
    does not decay (integrator noise, or a steady response) is taken as it is."""
    if previous is None:
        return np.inf
    est = []
    for D, P in zip(changes, previous):
        if D == 0.0:
            est.append(0.0)
            continue
        ratio = D / max(P, 1e-300)
        if ratio < CLEAR_DECAY:   # a transient visibly decaying: extrapolate its tail
            r = ratio ** (1.0 / cycles_per_chunk)
            est.append(D * max(1.0, r / (1.0 - r)))
        else:                     # a plateau (integrator noise) or a steady response
            est.append(D)
    return min(est)


@dataclass(frozen=True)
class SteadyStateProblem:
    """One setting's forced response, as `steady_states` and
    `solve.periodic_steady_states` solve it at every frequency.

    Parameters
    ----------
    ci : compiled.CycleIntegrator
        The cycle integrator (model, output grid, axis, tolerances).
    x0 : array_like
        The static equilibrium every frequency starts from (full state vector).
    pvec : array_like
        The model's parameter vector.
    amplitude : float
        Excitation amplitude (m/s^2).
    stick_index : int
        Index of the output (stick angle) state.

    Examples
    --------
    >>> SteadyStateProblem(None, [0.0], [1.0], 0.5, 0).amplitude
    0.5
    """
    ci: object
    x0: object
    pvec: object
    amplitude: float
    stick_index: int

    @classmethod
    def at_rest(cls, pm, amplitude, pvec=None):
        """The problem of model `pm` about the equilibrium a free response reaches from its
        reference posture, with the default cycle integrator (`pvec`: default parameters).

        Examples
        --------
        >>> from pilotbdft.pilot.assembly import build_pilot_model
        >>> SteadyStateProblem.at_rest(build_pilot_model(with_pilot=False), 0.1).amplitude
        0.1
        """
        from pilotbdft.analysis.compiled import cycle_integrator
        eq = pm.equations()
        pvec = eq.p_default if pvec is None else pvec
        x_eq, _ = settle(eq, pvec, eq.state_vector(pm.initial_state(0.0)))
        return cls(cycle_integrator(eq), x_eq, pvec, amplitude, eq.state_slices[pm.stick_state].start)


@dataclass(frozen=True)
class SweepIO:
    """Where a sweep's units come from and go, and how it reports.

    Parameters
    ----------
    done : dict or None
        freq_key -> (row, spectrum[, carry]) of units already computed.
    on_unit : callable or None
        Called as on_unit(row, spectrum, carry) for each new unit as soon as it is finished.
    progress : object or None
        Has update(n); one step per frequency.
    check : callable or None
        Called between chunks; it may raise to stop.

    Examples
    --------
    >>> SweepIO().done is None
    True
    """
    done: dict | None = None
    on_unit: object = None
    progress: object = None
    check: object = None


def _io(io):
    """io, or an empty SweepIO."""
    return SweepIO() if io is None else io


def steady_states(problem: SteadyStateProblem, freqs, options=None, io=None) -> dict:
    """Drive every frequency to its periodic steady state by time marching.

    At most `batch` frequencies are integrated at once (bounded memory; each frequency's
    result does not depend on its companions); the first chunk is never analysed, and at
    least two chunks are marched.

    Parameters
    ----------
    problem : SteadyStateProblem
        The cycle integrator, equilibrium, parameters, amplitude and stick state.
    freqs : array_like
        Frequencies (Hz).
    options : sweep.SweepOptions, optional
        Its `tol` (steady-state tolerance), `max_cycles`, `batch` and `threads`; default
        tol 1e-3, 400 cycles, every frequency in one batch, one thread per core.
    io : SweepIO, optional
        ``on_unit(steady_state)`` for each frequency as soon as it is finished,
        ``progress.update(n)``, ``check()`` between chunks (``done`` is not read).

    Returns
    -------
    dict
        {freq: SteadyState}.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> problem = SteadyStateProblem.at_rest(build_pilot_model(with_pilot=False), 0.1)
    >>> out = steady_states(problem, [2.0])
    >>> out[2.0].converged, out[2.0].theta.size
    (True, 256)
    """
    tol, max_cycles, batch, threads = ((1e-3, 400, None, None) if options is None else
                                       (options.tol, options.max_cycles, options.batch,
                                        options.threads))
    io = _io(io)
    if getattr(problem.ci.eq, "delay_line", None) is not None:
        return _delayed_steady_states(problem, freqs, max_cycles, io)
    on_done, progress, check = io.on_unit, io.progress, io.check
    ci, x0, pvec = problem.ci, problem.x0, problem.pvec
    amplitude, stick_index = problem.amplitude, problem.stick_index
    if not tol > 0:
        raise ValueError(f"steady-state tolerance must be > 0, got {tol}")
    n, k = ci.points_per_cycle, ci.cycles
    min_cycles = 2 * k
    queue = [float(f) for f in freqs]
    batch = max(1, int(batch or len(queue) or 1))
    state, used, previous, done = {}, {}, {}, {}
    pending = []
    while pending or queue:
        while queue and len(pending) < batch:
            f = queue.pop(0)
            state[f], used[f], previous[f] = np.array(x0, float), 0, None
            pending.append(f)
        if check is not None:
            check()
        F = ci.batch(len(pending), threads)
        X0 = np.column_stack([state[f] for f in pending])
        P = np.repeat(np.asarray(pvec, float)[:, None], len(pending), 1)
        XR = np.repeat(np.asarray(x0, float)[:, None], len(pending), 1)  # deviations from x0
        out = np.array(_solver_call("sweep", F, X0, P, np.array(pending)[None, :],
                                    np.full((1, len(pending)), float(amplitude)), XR,
                                    freq=pending[0] if len(pending) == 1 else None))
        nxt = []
        for j, f in enumerate(pending):
            traj = out[:, j * n * k:(j + 1) * n * k] if len(pending) > 1 else out
            used[f] += k
            state[f] = traj[:, -1].copy()
            theta = traj[stick_index]
            if not np.all(np.isfinite(theta)):
                raise SolverError("sweep", "the response became non-finite (unstable model)", f)
            changes = _cycle_changes(theta, n)
            change = _remaining(changes, previous[f], k)
            previous[f] = changes
            # the first chunk always holds the start-up transient: never analyse it
            if (change <= tol and used[f] >= min_cycles) or used[f] >= max_cycles:
                tau = used[f] - k + np.arange(1, n * k + 1) / n
                res = SteadyState(f, tau, theta, used[f], bool(change <= tol), change, state[f])
                done[f] = res
                if on_done:
                    on_done(res)
                del state[f]
            else:
                nxt.append(f)
        if progress is not None:
            progress.update(len(pending) - len(nxt))
        pending = nxt
    return done


def _delayed_steady_states(problem, freqs, max_cycles, io) -> dict:
    """`steady_states` of a model with a reflex delay: each frequency by the delay march
    (`delay_march.delay_march`), its last period put on the integrator's output grid."""
    from pilotbdft.analysis.steady.delay_march import DelayMarchOptions, delay_march
    from pilotbdft.analysis.steady.samples import resample
    ci, done = problem.ci, {}
    n, k = ci.points_per_cycle, ci.cycles
    o = DelayMarchOptions(max_cycles=int(max_cycles), axis=ci.axis)
    for f in (float(x) for x in freqs):
        if io.check is not None:
            io.check()
        r = delay_march(ci.eq, problem.x0, problem.pvec, problem.amplitude, f,
                        problem.stick_index, o)
        period = np.roll(resample(r.theta[None, :], n)[0], -1)   # at tau = 1/n .. 1
        res = SteadyState(f, r.cycles - k + np.arange(1, n * k + 1) / n, np.tile(period, k),
                          r.cycles, r.converged, r.change, None)
        done[f] = res
        if io.on_unit:
            io.on_unit(res)
        if io.progress is not None:
            io.progress.update(1)
    return done


def parse_freqs(spec: str) -> np.ndarray:
    """Frequencies from text.

    Parameters
    ----------
    spec : str
        '0.8:8:20' (start:stop:count, log-spaced) or '1,2,3' (Hz).

    Returns
    -------
    ndarray
        The frequencies (Hz); ValueError with one clear line for a bad list.

    Examples
    --------
    >>> parse_freqs("1:4:3")
    array([1., 2., 4.])
    """
    spec = str(spec).strip()
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            a, b, n = float(a), float(b), int(n)
            if n < 1:
                raise ValueError("count must be >= 1")
            if a <= 0 or b <= 0:
                raise ValueError("frequencies must be > 0 Hz")
            if b < a:
                raise ValueError("stop must be >= start")
            f = np.geomspace(a, b, n) if n > 1 else np.array([a])
        else:
            f = np.array([float(s) for s in spec.split(",") if s.strip()])
    except ValueError as exc:
        raise ValueError(f"bad frequency list '{spec}': {exc}") from None
    if f.size == 0:
        raise ValueError(f"bad frequency list '{spec}': empty")
    if np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"bad frequency list '{spec}': frequencies must be finite and > 0 Hz")
    return f
