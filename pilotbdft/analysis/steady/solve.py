"""The harmonic-balance sweep: continuation over frequency (`periodic_sweep`) and the
drop-in for the marched steady states that confirms by marching what it flags
(`periodic_steady_states`). The solver of one frequency is `periodic.PeriodicProblem`."""
from __future__ import annotations

import dataclasses

from pilotbdft.analysis.steady.marching import _io, steady_states
from pilotbdft.analysis.steady.options import HarmonicBalanceOptions, hb_options
from pilotbdft.analysis.steady.periodic import PeriodicProblem
from pilotbdft.analysis.steady.samples import (harmonic_tail as _harmonic_tail, harmonics_needed as
                                               _harmonics_needed)
from pilotbdft.analysis.steady.tolerances import PIN_DECAY

__all__ = ["periodic_sweep", "periodic_steady_states"]


def periodic_sweep(problem, freqs, on_done=None, progress=None, carry=None,
                   options: HarmonicBalanceOptions | None = None, **changes):
    """Solve every frequency in ascending order, by continuation.

    Each frequency starts from its linearised solution plus the nonlinear correction found
    at the previous one (`PeriodicProblem.continued`): that of `carry` for the first.
    Each solution's `carry` is what the next one continues from, so a sweep resumed from
    it repeats the uninterrupted one bit for bit.

    Parameters
    ----------
    problem : PeriodicProblem
        The setting.
    freqs : array_like
        Frequencies (Hz).
    on_done : callable, optional
        Called with each PeriodicSolution as soon as it is solved.
    progress : object, optional
        Has update(n); one step per frequency.
    carry : tuple, optional
        A solution's `carry` (e.g. stored with a finished unit below the first frequency).
    options : HarmonicBalanceOptions, optional
        The solver's options (`n_points` and `oversample` are where the first frequency
        starts; later ones start at what the carried orbit needed).
    **changes
        Fields of `options` to replace.

    Returns
    -------
    dict
        {freq: PeriodicSolution}.

    Examples
    --------
    >>> from pilotbdft.analysis.equilibrium import settle
    >>> from pilotbdft.analysis.steady.periodic import PeriodicProblem
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model(with_pilot=False)
    >>> eq = pm.equations()
    >>> x_eq, _ = settle(eq, eq.p_default, eq.state_vector(pm.initial_state(0.0)))
    >>> prob = PeriodicProblem(eq, x_eq, eq.p_default, 0.1,
    ...                        output_index=eq.state_slices[pm.stick_state].start)
    >>> sols = periodic_sweep(prob, [1.0, 2.0], floquet_points=0)
    >>> [s.converged for s in sols.values()]
    [True, True]
    """
    o = hb_options(options, changes, "periodic_sweep()")
    done, n_points, tol = {}, int(o.n_points), o.harmonic_tol
    M = int(o.oversample if carry is None else carry[2])
    for f in sorted(float(x) for x in freqs):
        N = n_points
        if carry is not None:   # as many harmonics as the carried orbit needed
            N = max(N, 2 * (_harmonics_needed(_harmonic_tail(carry[1])[1], tol) + 1))
            N = min(N, int(o.n_max))
        sol = problem.solve(f, start=problem.continued(f, carry, N),
                            options=dataclasses.replace(o, n_points=N, oversample=M))
        if sol.converged:   # the next starts with its harmonics and oversampling
            carry, M = (f, sol.states, sol.oversample), sol.oversample
        sol.carry = carry
        done[f] = sol
        if on_done:
            on_done(sol)
        if progress is not None:
            progress.update(1)
    return done


def periodic_steady_states(problem, freqs, options=None, io=None, carry=None,
                           hb: HarmonicBalanceOptions | None = None):
    """Drop-in for `bdft.steady_states`: harmonic balance, flagged frequencies marched.

    Harmonic balance from the equilibrium at every frequency; a frequency it flags (not
    converged, unstable or period-doubling orbit) is confirmed by time marching with the
    cycle integrator, whose result then stands. Results carry the integrator's output
    grid (its cycles periods of its points_per_cycle points), so fits and spectra are
    unchanged, and the continuation's `carry` (`periodic_sweep`).

    Parameters
    ----------
    problem : bdft.SteadyStateProblem
        The cycle integrator, equilibrium, parameters, amplitude and stick state.
    freqs : array_like
        Frequencies (Hz).
    options : SweepOptions, optional
        Its `threads` (the harmonic balance's, and the march's with `tol`, `max_cycles`
        and `batch`); default as `bdft.steady_states`.
    io : SweepIO, optional
        ``on_unit(solution)`` for each frequency as soon as it is finished, ``progress``
        (one step per frequency), ``check()`` between frequencies and chunks.
    carry : tuple, optional
        The carry of a solved frequency below the first (`periodic_sweep`).
    hb : HarmonicBalanceOptions, optional
        The harmonic balance's options (default: the sweep's, `pin_decay` PIN_DECAY);
        the output grid is always the integrator's.

    Returns
    -------
    dict
        {freq: PeriodicSolution or bdft.SteadyState}.

    Examples
    --------
    >>> from pilotbdft.analysis.steady.marching import SteadyStateProblem
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> problem = SteadyStateProblem.at_rest(build_pilot_model(with_pilot=False), 0.1)
    >>> out = periodic_steady_states(problem, [2.0])
    >>> out[2.0].cycles_used, out[2.0].theta.size
    (0, 256)
    """
    ci, io = problem.ci, _io(io)
    prob = PeriodicProblem(ci.eq, problem.x0, problem.pvec, problem.amplitude, axis=ci.axis,
                           output_index=problem.stick_index,
                           threads=getattr(options, "threads", None))
    o = dataclasses.replace(HarmonicBalanceOptions(pin_decay=PIN_DECAY) if hb is None else hb,
                            cycles=ci.cycles, points_per_cycle=ci.points_per_cycle)
    done, flagged, carried = {}, [], {}

    def keep(sol):
        if io.check is not None:
            io.check()
        if sol.flag:
            flagged.append(sol.freq)
            carried[sol.freq] = sol.carry
            return
        done[sol.freq] = sol
        if io.on_unit:
            io.on_unit(sol)
        if io.progress is not None:
            io.progress.update(1)
    periodic_sweep(prob, freqs, on_done=keep, carry=carry, options=o)
    if flagged:
        def marched(ss):   # the continuation went on past it from the one before
            ss.carry = carried.get(ss.freq)
            if io.on_unit:
                io.on_unit(ss)
        done.update(steady_states(problem, flagged, options,
                                  dataclasses.replace(io, on_unit=marched)))
    return done
