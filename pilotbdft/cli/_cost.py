"""A cost estimate before long work: the expected number of units and the time they take
at measured unit costs, printed as one line; past the budget the command is refused unless
--yes. The unit costs were measured on the development machine (2 cores, shared by other
jobs at the time, so they are on the slow side); a faster machine finishes sooner."""
from __future__ import annotations

import sys

from pilotbdft.cli._common import UserError

__all__ = ["UNIT_COST_S", "BUDGET_S", "estimate", "population_estimate", "yes_opt"]

# assumption: 30 min, above the default `claims` run (~7 min, the longest default command
# recorded in docs/runs) with room to spare, below what a user waits for without asking
BUDGET_S = 1800.0

# unit -> (seconds per unit, how it was measured)
UNIT_COST_S = {
    "fit evaluation (linear forward)": (
        0.66, "measured: `fit --forward linear --max-evaluations 1 --a0 0.05` on 3 frequencies, "
              "--grid 12 (116.4 s) minus --grid 2 (24.2 s) over the 140 extra grid points"),
    "fit evaluation (nonlinear forward)": (
        2.5, "measured: `fit --forward nonlinear --max-evaluations 1 --a0 0.05` on 3 "
             "frequencies, --grid 3 (32.8 s) minus --grid 2 (20.3 s) over the 5 extra grid "
             "points"),
    "claims reading": (
        52.5, "recorded: docs/runs/claims (`claims`, 8 readings, 17:42-17:49 UTC, 7 min) / 8"),
    "rpc population pilot": (
        6.9, "measured: `rpc --population 6 --seed 0 --a0 0.05` (51.5 s) minus "
             "`--population 2` (23.9 s), / 4"),
    "rpc population pilot (a0 per pilot)": (
        10.5, "measured: `rpc --population 2 --seed 0 --a0 per-pilot` (30.3 s) minus "
              "`--population 1` (19.8 s)"),
    # one (pilot, setting) task of `population` at its default 12 frequencies, one thread;
    # the fixed-a0 task is the sweep alone, which scales with the frequencies
    "population task (a0 optimised)": (
        57.5, "measured: `python benchmarks/population_unit.py` 2026-12-24 02:08 UTC, median "
              "of 3 pilots (20.4, 57.5, 111 s) at 12 frequencies, 1 thread, load average 4.5 "
              "before and 3.8 after on 2 cores; each includes compiling the pilot's own "
              "CVODES adjoint library (7-21 s)"),
    "population task (fixed a0)": (
        2.8, "measured: `python benchmarks/population_unit.py` 2026-12-24 02:08 UTC, median "
             "of 3 pilots (0.8, 2.8, 3.3 s) with a0 = 0.05 at 12 frequencies, 1 thread, load "
             "average 4.5 before and 3.8 after on 2 cores (the shared model's native "
             "Jacobian in the cache)"),
}
POPULATION_FREQS = 12   # the frequencies of the population tasks measured above


def _duration(seconds) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min" if seconds < 7200 \
        else f"{seconds / 3600:.1f} h"


def estimate(args, what, units, unit, per_unit=1.0, parallel=1):
    """Print the expected work of `what` (one line on stderr) and refuse it past BUDGET_S
    unless --yes.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (its ``yes``).
    what : str
        The work, as the user asked for it (e.g. ``"fit --grid 30"``).
    units : int
        How many units.
    unit : str
        A key of UNIT_COST_S.
    per_unit : float
        Units of UNIT_COST_S in one unit counted here (e.g. frequencies per evaluation).
    parallel : int
        Units that run at the same time (worker processes); assumption: ideal scaling.

    Returns
    -------
    float
        The expected time, s.

    Examples
    --------
    >>> import argparse
    >>> round(estimate(argparse.Namespace(yes=False), "demo", 10, "claims reading"))
    525
    """
    cost, source = UNIT_COST_S[unit]
    parallel = max(1, int(parallel))
    seconds = units * per_unit * cost / parallel
    work = f"{units} {unit}s x {per_unit * cost:.3g} s" + (f" / {parallel} workers" if parallel > 1
                                                          else "")
    line = f"estimate: {what}: {work} = about {_duration(seconds)} ({source})"
    if seconds > BUDGET_S and not getattr(args, "yes", False):
        raise UserError(f"{what}: about {_duration(seconds)} ({work}), past the budget of "
                        f"{_duration(BUDGET_S)}; ask for less, or add --yes to run it")
    import os
    if os.environ.get("PILOTBDFT_PROGRESS") != "0":
        print(f"pilotbdft: {line}", file=sys.stderr)
    return seconds


def population_estimate(args, n_settings, n_freqs):
    """The estimate of `population` (see `estimate`): (n + 1) tasks per setting (every
    pilot and the nominal one), each the measured task scaled with the frequencies (the
    sweep's share; the optimisation of a0 does not depend on them), on the local cluster's
    workers at once (inline and on a remote scheduler of unknown size: one at a time).

    Parameters
    ----------
    args : argparse.Namespace
        The command line (its ``n``, ``a0``, ``workers``, ``scheduler`` and ``yes``).
    n_settings : int
        Settings every pilot is swept at.
    n_freqs : int
        Frequencies of each sweep.

    Returns
    -------
    float
        The expected time, s.

    Examples
    --------
    >>> import argparse
    >>> args = argparse.Namespace(n=9, a0="0.05", workers=1, scheduler=None, yes=False)
    >>> sweep = UNIT_COST_S["population task (fixed a0)"][0]
    >>> abs(population_estimate(args, 1, 2 * POPULATION_FREQS) - 10 * 2 * sweep) < 1e-9
    True
    """
    import os
    fixed = UNIT_COST_S["population task (fixed a0)"][0]
    unit = "population task (fixed a0)" if getattr(args, "a0", None) else \
        "population task (a0 optimised)"
    cost = UNIT_COST_S[unit][0]
    per_task = cost - fixed + fixed * n_freqs / POPULATION_FREQS   # optimisation + sweep
    tasks = (args.n + 1) * n_settings
    local = getattr(args, "scheduler", None) is None
    workers = (getattr(args, "workers", None) or os.cpu_count() or 1) if local else 1
    what = (f"population --n {args.n} ({n_settings} setting{'s' if n_settings > 1 else ''}, "
            f"{n_freqs} frequenc{'ies' if n_freqs > 1 else 'y'})")
    return estimate(args, what, tasks, unit, per_task / cost, min(workers, tasks))


def yes_opt(sp):
    """--yes: run past the time budget."""
    sp.add_argument("--yes", action="store_true",
                    help=f"run even when the estimate exceeds the budget ({_duration(BUDGET_S)})")
