"""A cost estimate before long work: the expected number of units and the time they take
at measured unit costs, printed as one line; past the budget the command is refused unless
--yes. The unit costs were measured on the development machine (2 cores, shared by other
jobs at the time, so they are on the slow side); a faster machine finishes sooner."""
from __future__ import annotations

import sys

from pilotbdft.cli._common import UserError

__all__ = ["UNIT_COST_S", "BUDGET_S", "estimate", "yes_opt"]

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
}


def _duration(seconds) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min" if seconds < 7200 \
        else f"{seconds / 3600:.1f} h"


def estimate(args, what, units, unit, per_unit=1.0):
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

    Returns
    -------
    float
        The expected time, s.

    Examples
    --------
    >>> import argparse, os
    >>> os.environ["PILOTBDFT_PROGRESS"] = "0"
    >>> round(estimate(argparse.Namespace(yes=False), "demo", 10, "claims reading"))
    525
    >>> del os.environ["PILOTBDFT_PROGRESS"]
    """
    cost, source = UNIT_COST_S[unit]
    seconds = units * per_unit * cost
    line = (f"estimate: {what}: {units} {unit}s x {per_unit * cost:.3g} s = about "
            f"{_duration(seconds)} ({source})")
    if seconds > BUDGET_S and not getattr(args, "yes", False):
        raise UserError(f"{what}: about {_duration(seconds)} ({units} {unit}s x "
                        f"{per_unit * cost:.3g} s), past the budget of {_duration(BUDGET_S)}; "
                        "ask for less, or add --yes to run it")
    import os
    if os.environ.get("PILOTBDFT_PROGRESS") != "0":
        print(f"pilotbdft: {line}", file=sys.stderr)
    return seconds


def yes_opt(sp):
    """--yes: run past the time budget."""
    sp.add_argument("--yes", action="store_true",
                    help=f"run even when the estimate exceeds the budget ({_duration(BUDGET_S)})")
