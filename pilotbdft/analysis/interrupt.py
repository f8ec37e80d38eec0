"""Ctrl-C that is honoured inside CasADi calls and reported as one line.

CasADi checks for Python signals inside CVODES' right-hand side; a KeyboardInterrupt there
ends the call within milliseconds, but as a RuntimeError ("CV_RHSFUNC_FAIL") with the
cause lost. `handling()` installs a SIGINT handler that records the request and raises
KeyboardInterrupt; `solver_errors.solver_call` turns a RuntimeError raised while an
interrupt is pending back into KeyboardInterrupt, and long loops call `check()` between
chunks. SUNDIALS' own messages are switched off by the integrators' option
"disable_internal_warnings" (`solver_errors.SUNDIALS_QUIET`); every failure still ends as an exception
or a result flag. A second Ctrl-C ends the process at once (every write is a transaction
or a rename, so that is safe).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["handling", "requested", "check", "reported", "GRACE_S"]

_event = threading.Event()


def requested() -> bool:
    """True once Ctrl-C was pressed inside `handling()`."""
    return _event.is_set()


def check():
    """Raise KeyboardInterrupt if an interrupt is pending (call between chunks of work)."""
    if _event.is_set():
        raise KeyboardInterrupt


def _handler(signum, frame):
    if _event.is_set():       # second Ctrl-C: stop now
        os.write(2, b"pilotbdft: interrupted twice; stopped at once (committed results are kept)\n")
        os._exit(130)
    _event.set()
    raise KeyboardInterrupt


GRACE_S = 2.0   # seconds a Ctrl-C may wait for the code to reach a check

# The watchdog: a separate small process, fed by the C-level signal handler through
# signal.set_wakeup_fd. Python runs its own handler only between bytecodes, so while a
# long C++ call holds the interpreter (CasADi building an integrator's derivatives can
# take tens of seconds) nothing in this process can react; the watchdog still can. If the
# process has not reported the interrupt itself GRACE_S after Ctrl-C, the watchdog prints
# the one line and ends it with SIGKILL, which is safe: every write is a transaction or a
# rename.
_WATCHDOG = """
import os, sys, time, signal
pid, grace, line = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
while True:
    b = os.read(0, 64)
    if not b or b"D" in b:
        sys.exit(0)
    t_end = time.monotonic() + grace
    os.set_blocking(0, False)
    while time.monotonic() < t_end:
        try:
            b = os.read(0, 64)
            if not b or b"D" in b:
                sys.exit(0)
        except BlockingIOError:
            pass
        time.sleep(0.05)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        sys.exit(0)
    os.write(2, (line + chr(10)).encode())
    os.kill(pid, signal.SIGKILL)
    sys.exit(0)
"""
_pipe = []   # (write end of the watchdog's pipe, its Popen) of each active handling()
STOP_S = 5.0   # seconds the watchdog gets to end on SIGTERM before SIGKILL


def _start_watchdog(line):
    import subprocess
    r, w = os.pipe()
    try:
        proc = subprocess.Popen([sys.executable, "-c", _WATCHDOG, str(os.getpid()), str(GRACE_S),
                                 line], stdin=r, stdout=subprocess.DEVNULL, close_fds=True,
                                start_new_session=True)   # a Ctrl-C of the terminal does not reach it
    except OSError:
        os.close(r)
        os.close(w)
        return None
    os.close(r)
    os.set_blocking(w, False)
    _pipe.append((w, proc))
    return signal.set_wakeup_fd(w, warn_on_full_buffer=False)


def _stop_watchdog():
    """End the watchdog and reap it, so that no process outlives the block: its pipe is
    closed (at EOF it would exit by itself, but a watchdog still starting up would take
    its time) and it is terminated, killed if it has not ended within STOP_S. This process
    reports any interrupt itself from here on, so the watchdog has nothing left to do.
    SIGINT is held back in this thread meanwhile (delivered afterwards); a Ctrl-C that
    another thread takes still leaves the watchdog reaped."""
    import subprocess
    w, proc = _pipe.pop()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        os.close(w)
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=STOP_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    except BaseException:   # a Ctrl-C taken by another thread, raised here
        proc.kill()
        proc.wait()
        raise
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def reported():
    """Tell the watchdog that this process reports the interrupt itself."""
    for w, _ in _pipe:
        try:
            os.write(w, b"D")
        except OSError:
            pass


@contextlib.contextmanager
def handling(watchdog_line=None):
    """Install the SIGINT handler for the duration of the block (main thread only). With
    `watchdog_line`, a watchdog process prints it and ends this process if a Ctrl-C is not
    honoured within GRACE_S seconds (a long C++ call); it is ended and reaped when the
    block ends, however it ends, so no process outlives the block."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _event.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    old_fd = _start_watchdog(watchdog_line) if watchdog_line else None
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if old_fd is not None:
            signal.set_wakeup_fd(old_fd)
            _stop_watchdog()
