"""Ctrl-C that is honoured inside CasADi calls and reported as one line.

CasADi checks for Python signals inside CVODES' right-hand side; a KeyboardInterrupt there
ends the call within milliseconds, but as a RuntimeError ("CV_RHSFUNC_FAIL") with the
cause lost, and SUNDIALS prints two lines to the C-level stderr. `handling()` installs a
SIGINT handler that records the request, silences the C-level stderr (so those lines never
reach the user) and raises KeyboardInterrupt; `analysis.bdft` turns a RuntimeError raised
while an interrupt is pending back into KeyboardInterrupt, and long loops call `check()`
between chunks. A second Ctrl-C ends the process at once (every write is a transaction or
a rename, so that is safe).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["handling", "requested", "check", "restore_stderr", "quiet_c_stderr"]

_event = threading.Event()
_saved_fd = []


def requested() -> bool:
    """True once Ctrl-C was pressed inside `handling()`."""
    return _event.is_set()


def check():
    """Raise KeyboardInterrupt if an interrupt is pending (call between chunks of work)."""
    if _event.is_set():
        raise KeyboardInterrupt


def _silence_c_stderr():
    """Point file descriptor 2 at /dev/null, keeping the real one (idempotent)."""
    if _saved_fd:
        return
    try:
        sys.stderr.flush()
        _saved_fd.append(os.dup(2))
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
    except OSError:
        pass


def restore_stderr():
    """Give file descriptor 2 back (after an interrupt or a quiet call silenced it)."""
    if _saved_fd:
        fd = _saved_fd.pop()
        os.dup2(fd, 2)
        os.close(fd)


@contextlib.contextmanager
def quiet_c_stderr():
    """Silence what C code (SUNDIALS) prints to stderr during the block; Python's own
    messages go through the same descriptor, so keep the block to one solver call."""
    outer = bool(_saved_fd)
    _silence_c_stderr()
    try:
        yield
    finally:
        if not outer and not _event.is_set():   # after Ctrl-C stay quiet until the report
            restore_stderr()


def _handler(signum, frame):
    if _event.is_set():       # second Ctrl-C: stop now
        restore_stderr()
        os.write(2, b"pilotbdft: interrupted twice; stopped at once (committed results are kept)\n")
        os._exit(130)
    _event.set()
    _silence_c_stderr()
    raise KeyboardInterrupt


@contextlib.contextmanager
def handling():
    """Install the SIGINT handler for the duration of the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _event.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        restore_stderr()
