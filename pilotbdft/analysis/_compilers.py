"""Running the C compiler for `analysis.native`: the commands that build a library, run
in parallel, each in a process group of its own that is killed as a whole (the driver gcc
and its cc1, as) on a timeout, a failure, a Ctrl-C or any error; a progress line on stderr
while they run."""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pilotbdft.analysis import interrupt

SHARED = ("-shared", "-fPIC")
TIMEOUT_S = 600
PROGRESS_S = 10.0


def commands(cc, level, srcs, out: Path):
    """The compiler runs that build `out` from `srcs` at `level`: one (compile and link)
    for one source; else one `-c` per source, to run at the same time, and the link."""
    if len(srcs) == 1:
        return [[cc, *level, *SHARED, srcs[0], "-o", str(out)]]
    objs = [os.path.splitext(src)[0] + ".o" for src in srcs]
    return [*([cc, *level, "-fPIC", "-c", src, "-o", obj] for src, obj in zip(srcs, objs)),
            [cc, *SHARED, *objs, "-o", str(out)]]


def compile_library(cmds, out: Path, lib: Path, nice=0) -> Path:
    """Run the compiler commands `cmds` (under `nice` when it is > 0 and nice(1) exists):
    all but the last at the same time (up to one per core), then the last (the link,
    or the only command); then move `out` into place atomically (a reader finds either no
    file or a whole one)."""
    started = time.monotonic()
    prefix = ["nice", "-n", str(nice)] if nice > 0 and shutil.which("nice") else []
    *parts, last = [[*prefix, *cmd] for cmd in cmds]
    if parts:
        run_compilers(parts, jobs=os.cpu_count() or 1, label=lib.name)
    run_compiler(last, label=lib.name)
    os.replace(out, lib)
    print(f"pilotbdft: compiled {lib.name} in {time.monotonic() - started:.1f} s",
          file=sys.stderr, flush=True)
    return lib


def run_compiler(cmd, timeout=TIMEOUT_S, label=None):
    """Run the compiler command `cmd` and wait for it (`run_compilers`)."""
    run_compilers([cmd], 1, timeout, label)


def run_compilers(cmds, jobs=1, timeout=TIMEOUT_S, label=None):
    """Run the compiler commands `cmds`, up to `jobs` at once in the given order, each in
    a process group of its own, and wait for them all. On a timeout (of the whole), a
    failed command, a pending Ctrl-C (`interrupt.check`, also on another thread) or any
    other exception while waiting, every group still running (the driver gcc and its
    cc1, as) is killed before the error is raised. Their messages go to files: a pipe
    could fill and stall them. A progress line on stderr every PROGRESS_S (for `label`)."""
    pending, running = list(cmds), []
    start = time.monotonic()
    said = start
    with contextlib.ExitStack() as files:
        try:
            while pending or running:
                while pending and len(running) < max(1, jobs):
                    cmd, err = pending.pop(0), files.enter_context(tempfile.TemporaryFile())
                    running.append((subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                                     stdout=subprocess.DEVNULL, stderr=err,
                                                     process_group=0), cmd, err))
                try:
                    running[0][0].wait(timeout=0.1)
                except subprocess.TimeoutExpired:
                    pass
                for item in [r for r in running if r[0].poll() is not None]:
                    running.remove(item)
                    proc, cmd, err = item
                    if proc.returncode:
                        err.seek(0)
                        raise subprocess.CalledProcessError(
                            proc.returncode, cmd, stderr=err.read().decode(errors="replace"))
                now = time.monotonic()
                if (pending or running) and now > start + timeout:
                    raise subprocess.TimeoutExpired(cmds[0], timeout)
                if label and now - said >= PROGRESS_S:
                    said = now
                    print(f"pilotbdft: still compiling {label}, {now - start:.0f} s",
                          file=sys.stderr, flush=True)
                interrupt.check()
        except BaseException:
            for proc, _, _ in running:
                kill_group(proc)
            raise


def kill_group(proc):
    """SIGKILL to the compiler's process group (what is left of it), then reap the driver."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
