"""Progress as plain lines, for logs and notebooks (stderr not a terminal): see
`LineProgress`; `cli._common.progress` chooses it or a tqdm bar."""
from __future__ import annotations

import sys

__all__ = ["LineProgress"]


class LineProgress:
    """Progress as plain lines on stderr, for logs and notebooks: from a second after the
    run started (`start_run`), at most once per ``PILOTBDFT_PROGRESS_SECONDS`` (default
    5 s), one line per stage running then, printed by a background thread
    (so a single long unit shows too): ``pilotbdft: progress: <stage>: <done>/<total>
    <unit>, <elapsed> s``; a stage that printed gets a closing line. A run done within a
    second prints nothing.

    Parameters
    ----------
    total : int or None
        Units of work (None: unknown).
    desc : str
        The stage.
    unit : str
        What one unit is.

    Examples
    --------
    >>> with LineProgress(2, "demo", "freq") as bar:
    ...     bar.update(2)
    >>> bar.line().startswith("pilotbdft: progress: demo: 2/2 freq")
    True
    """
    _active: list = []
    _lock = None
    _thread = None
    _next = None

    def __init__(self, total, desc, unit="it"):
        import threading
        import time
        cls = type(self)
        if cls._lock is None:
            cls._lock = threading.Lock()
        self.total, self.desc, self.unit, self.n = total, desc, unit, 0
        self.postfix, self.printed, self.start = "", False, time.monotonic()
        with cls._lock:
            cls._active.append(self)
            if cls._next is None:
                cls._next = self.start + _interval()
            if cls._thread is None:   # one heartbeat thread for the process
                cls._thread = threading.Thread(target=cls._heartbeat, daemon=True,
                                               name="pilotbdft-progress")
                cls._thread.start()

    @classmethod
    def start_run(cls):
        """The run starts now: its first line comes a second later (if a stage runs then),
        the next ones one interval apart."""
        import time
        cls._next = time.monotonic() + min(1.0, _interval())

    def update(self, n=1):
        """Count `n` more units done."""
        self.n += n or 0

    def set_postfix(self, **values):
        """Show `values` (``J=0.12``) after the count."""
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def line(self) -> str:
        """The progress line as it is now."""
        import time
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        extra = f", {self.postfix}" if self.postfix else ""
        return (f"pilotbdft: progress: {self.desc}: {done} {self.unit}{extra}, "
                f"{time.monotonic() - self.start:.0f} s")

    def close(self, finished=True):
        """End the stage (a closing line if it printed before and `finished`)."""
        cls = type(self)
        with cls._lock:
            if self not in cls._active:
                return
            cls._active.remove(self)
            if self.printed and finished:
                _print_line(self.line() + " (done)")

    def __enter__(self):
        return self

    def __exit__(self, kind, *exc):
        self.close(finished=kind is None)   # a failure or Ctrl-C reports itself
        return False

    @classmethod
    def _heartbeat(cls):
        import time
        while True:
            time.sleep(0.2)
            with cls._lock:
                now = time.monotonic()
                if not cls._active or now < cls._next:
                    continue
                cls._next = now + _interval()
                for bar in list(cls._active):
                    bar.printed = True
                    _print_line(bar.line())


def _interval() -> float:
    import os
    try:
        return max(0.1, float(os.environ.get("PILOTBDFT_PROGRESS_SECONDS", "5")))
    except ValueError:
        return 5.0


def _print_line(text):
    try:
        print(text, file=sys.stderr, flush=True)
    except (ValueError, OSError):   # stderr closed (a pipe reader gone): no progress then
        pass
