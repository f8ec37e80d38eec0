"""The harmonic-balance solver's options as one typed object (`HarmonicBalanceOptions`),
apart from the solver: `PeriodicProblem.solve`, `periodic_sweep` and
`periodic_steady_states` take it, or its fields as keywords."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pilotbdft.analysis.steady.tolerances import ALIAS_TOL, HARMONIC_TOL, HB_TOL, MAX_OVERSAMPLE

__all__ = ["HarmonicBalanceOptions", "hb_options"]


@dataclass(frozen=True)
class HarmonicBalanceOptions:
    """How `PeriodicProblem.solve` solves one frequency.

    Parameters
    ----------
    tol : float or None
        Relative residual of the harmonic-balance equations; None: HB_TOL (pilot, 20
        frequencies, against tol 1e-12: 1e-6 errs by 2.2e-7 in gain and 1.1e-5 deg at
        1 m/s^2, 8.2e-8 and 3.0e-6 deg at 5 m/s^2, i.e. <= 0.3 % of the 1e-4 / 0.01 deg
        accuracy goal; 1e-5 already used 0.94 % of the phase goal).
    max_iter : int
        Iterations at most per harmonic count.
    n_points, n_max : int
        Samples N per period to start with, and at most (N grows while the top retained
        harmonics hold more than `harmonic_tol` of the first).
    harmonic_tol : float
        Share of the first harmonic the top harmonics may hold (pilot at 1 m/s^2: dropping
        every harmonic above the 3rd changed the gain by < 1e-7 and the phase by < 2e-5 deg
        against 7 harmonics, so 1e-4 is far inside the goal).
    anderson : int
        Depth of the Anderson mixing.
    cycles, points_per_cycle : int
        The output grid: periods and samples per period of the returned stick angle.
    floquet_points : int
        Jacobian instants of the monodromy (0: no Floquet multipliers).
    probe_tol : float
        Residual at which the harmonic tail is first judged (more harmonics needed?).
    pin_cycles, pin_seconds, pin_decay, pin_rtol : float
        The march of the drift pin (`DriftPin.prepare`); the exact leaf pin needs none.
    oversample, max_oversample : int
        The rates are sampled at M N instants, M starting at `oversample` and doubling up
        to `max_oversample` while aliasing moves the output's first harmonic by more
        than `alias_tol` of it (inf: never checked).
    alias_tol : float
        See `oversample`.

    Examples
    --------
    >>> o = HarmonicBalanceOptions(tol=1e-10)
    >>> o.tol, o.n_points, o.solve_tol
    (1e-10, 16, 1e-10)
    >>> HarmonicBalanceOptions().solve_tol
    1e-06
    """
    tol: float | None = None
    max_iter: int = 80
    n_points: int = 16
    n_max: int = 256
    harmonic_tol: float = HARMONIC_TOL
    anderson: int = 15
    cycles: int = 4
    points_per_cycle: int = 64
    floquet_points: int = 8
    probe_tol: float = 1e-5
    pin_cycles: int = 0
    pin_seconds: float = 0.0
    pin_decay: float = 0.0
    pin_rtol: float = 1e-5
    oversample: int = 1
    max_oversample: int = MAX_OVERSAMPLE
    alias_tol: float = ALIAS_TOL

    @property
    def solve_tol(self) -> float:
        """The residual tolerance in use (`tol`, or HB_TOL when None)."""
        return HB_TOL if self.tol is None else float(self.tol)

    @property
    def pin_march(self) -> tuple:
        """(pin_cycles, pin_seconds, pin_decay, pin_rtol), as `DriftPin.prepare` takes them."""
        return self.pin_cycles, self.pin_seconds, self.pin_decay, self.pin_rtol


def hb_options(options=None, changes=None, where="harmonic balance") -> HarmonicBalanceOptions:
    """`options` (default HarmonicBalanceOptions()) with the field keywords `changes` on top.

    Parameters
    ----------
    options : HarmonicBalanceOptions or None
        The base options.
    changes : dict or None
        Field names and values that replace the base's.
    where : str
        The caller's name, for the TypeError an unknown keyword raises.

    Returns
    -------
    HarmonicBalanceOptions

    Examples
    --------
    >>> hb_options(HarmonicBalanceOptions(n_max=512), {"tol": 1e-9}).n_max
    512
    """
    base = HarmonicBalanceOptions() if options is None else options
    try:
        return dataclasses.replace(base, **(changes or {}))
    except TypeError as exc:   # an unknown keyword
        raise TypeError(f"{where}: {exc}") from None
