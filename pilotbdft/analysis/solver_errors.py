"""Solver calls that fail with a name: a CVODES failure inside a CasADi call becomes a
SolverError that says which phase failed and why, in words (and an interrupt that CasADi
turned into a RuntimeError is raised as KeyboardInterrupt)."""
from __future__ import annotations

from pilotbdft.analysis import interrupt

__all__ = ["SolverError", "solver_call", "SUNDIALS_QUIET"]

# CVODES options for every integrator the package builds: SUNDIALS prints its messages
# ("At t = ..., mxstep steps taken before reaching tout") to stderr otherwise, from every
# thread; the failure itself still ends the call as a RuntimeError (see solver_call)
SUNDIALS_QUIET = {"disable_internal_warnings": True}


class SolverError(RuntimeError):
    """CVODES failed (error test, convergence, too many steps) in a named phase."""

    def __init__(self, phase, detail, freq=None):
        self.phase, self.detail, self.freq = phase, detail, freq
        at = f" at {freq:g} Hz" if freq is not None else ""
        super().__init__(f"{phase}{at}: {detail}")


_CVODES_FLAGS = {"CV_TOO_MUCH_WORK": "the integrator's step limit was exhausted",
                 "CV_RHSFUNC_FAIL": "the right-hand side could not be evaluated",
                 "CV_CONV_FAILURE": "the Newton iteration did not converge",
                 "CV_ERR_FAILURE": "the error test failed repeatedly at the minimum step",
                 "CV_TOO_CLOSE": "the horizon is too short",
                 "CV_MEM_FAIL": "out of memory"}


def solver_call(phase, fn, *args, freq=None, **kw):
    """Call a CasADi function; a CVODES failure becomes a SolverError naming the phase.
    (An interrupt that CasADi turned into a RuntimeError is raised as KeyboardInterrupt.)"""
    try:
        return fn(*args, **kw)
    except RuntimeError as exc:
        if interrupt.requested():
            raise KeyboardInterrupt from exc
        text = str(exc)
        detail = next((f"{why} ({flag})" for flag, why in _CVODES_FLAGS.items() if flag in text),
                      text.strip().splitlines()[-1][:200] if text.strip() else "CVODES failed")
        raise SolverError(phase, detail, freq) from exc
