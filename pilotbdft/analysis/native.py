"""Native code for CasADi functions: compiled once per machine, cached on disk.

CasADi's virtual machine evaluates the pilot's right-hand side at 16 instants in ~1.1 ms;
the same function compiled by the system C compiler (-O1) takes ~0.5 ms, with identical
results (the same operations in the same order; benchmarks/periodic.py). Compiling takes a
few seconds, so the shared library is kept in the user's cache folder
(`PILOTBDFT_CACHE_DIR`, else `$XDG_CACHE_HOME/pilotbdft`, else `~/.cache/pilotbdft`), named
by a hash of the function's serialized form, CasADi's version, the compiler and its
flags: a later process that needs the same function loads it in milliseconds, and any
change to the model gives another file. Without a C compiler, if compiling fails, or with
`PILOTBDFT_NATIVE=0`, the function itself is returned: slower, never different.

Compilation runs in the calling process, never in the background: one line on stderr
says what is compiled and where it is kept. The compiler runs in a process group of its
own, killed as a whole (gcc and cc1) on a timeout, Ctrl-C or any error. Processes that
need the same library at the same time take turns on a lock file (`fcntl.flock`, released
by the kernel if a holder dies): one compiles, the others then load its file.

`wait=False` is for functions whose compilation costs more than a first run saves (the
pilot's full Jacobian: 13.7 s at -O1; the CVODES adjoint library of the optimiser: about
35 s and 580 MB of compiler memory): their library is used if it is in the cache, else
the function itself. `pilotbdft compile` (`jobs.compile`) builds them ahead of time,
inside `compiling()`, where `wait=False` compiles too.

`native_library` puts several functions into one library, where `ca.external(name, path)`
finds each by name: an integrator built on an external oracle asks it (by name) for the
functions it derives, so the oracle's derivatives can be native too.
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import casadi as ca

from pilotbdft.analysis import interrupt

__all__ = ["native", "native_library", "cache_dir", "compiling", "libraries"]

FLAGS = ("-O1", "-shared", "-fPIC")
TIMEOUT_S = 600
_LOCK = threading.RLock()
_LOADED: dict = {}
_PATHS: dict = {}   # key -> the library file loaded for it
_EAGER = [0]   # > 0 inside compiling(): wait=False compiles as well
_log = logging.getLogger(__name__)
_FAILURES = (OSError, RuntimeError, subprocess.SubprocessError)


def cache_dir() -> Path:
    """Where compiled functions are kept (created on first use)."""
    root = os.environ.get("PILOTBDFT_CACHE_DIR")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "pilotbdft")
    return Path(root) / "native"


def _compiler():
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


@contextlib.contextmanager
def compiling():
    """Compile every native function requested in the block, also those asked for with
    ``wait=False`` (which are otherwise used only when already in the cache).

    Returns
    -------
    context manager
        Process-wide while it is open (for the `pilotbdft compile` command).

    Examples
    --------
    >>> import casadi as ca
    >>> from pilotbdft.analysis import native
    >>> x = ca.SX.sym("x")
    >>> with native.compiling():   # compiled now (or found), kept in cache_dir()
    ...     g = native.native(ca.Function("square", [x], [x * x]), wait=False)
    >>> float(g(3.0))
    9.0
    """
    with _LOCK:
        _EAGER[0] += 1
    try:
        yield
    finally:
        with _LOCK:
            _EAGER[0] -= 1


def libraries() -> list:
    """The shared libraries this process has loaded from the cache.

    Returns
    -------
    list of pathlib.Path
        One per native function or library in use, in the order first loaded.

    Examples
    --------
    >>> from pilotbdft.analysis import native
    >>> all(p.suffix == ".so" and p.parent == native.cache_dir() for p in native.libraries())
    True
    """
    with _LOCK:
        return list(_PATHS.values())


def _key(text, cc):
    return hashlib.sha256("\n".join([text, ca.__version__, cc, *FLAGS]).encode()).hexdigest()[:24]


def native(fn: ca.Function, wait=True) -> ca.Function:
    """fn as native code (see the module docstring), or fn itself when that is not
    possible (or, with wait=False outside `compiling()`, not in the cache). Thread-safe:
    concurrent callers share one compilation."""
    cc = _compiler()
    if os.environ.get("PILOTBDFT_NATIVE", "1") == "0" or cc is None:
        return fn
    key = _key(fn.serialize(), cc)
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        lib = cache_dir() / f"{fn.name()}_{key}.so"
        if not lib.exists() and not (wait or _EAGER[0]):
            _log.info("%s runs on CasADi's VM: `pilotbdft compile` makes it native", fn.name())
            return fn
        try:
            if not lib.exists():
                _compile([fn], lib, cc)
            _LOADED[key] = ca.external(fn.name(), str(lib))
            _PATHS[key] = lib
        except _FAILURES as exc:
            _warn(fn.name(), exc)
            _LOADED[key] = fn
        return _LOADED[key]


def native_library(name: str, key: str, functions, wait=True):
    """The path of a shared library holding the CasADi functions `functions()` returns
    (each under its own name), or None when that is not possible (or, with wait=False
    outside `compiling()`, not in the cache). `key`: text that determines the functions
    (e.g. the serialized function they all derive from); the file is named by its hash
    with CasADi's version, the compiler and its flags, and kept like `native`'s.
    `functions` is called only when the library is compiled."""
    cc = _compiler()
    if os.environ.get("PILOTBDFT_NATIVE", "1") == "0" or cc is None:
        return None
    digest = _key(key, cc)
    with _LOCK:
        if digest in _LOADED:
            return _LOADED[digest]
        lib = cache_dir() / f"{name}_{digest}.so"
        if not lib.exists() and not (wait or _EAGER[0]):
            _log.info("%s runs on CasADi's VM: `pilotbdft compile` makes it native", name)
            return None
        try:
            if not lib.exists():
                _compile(functions, lib, cc)
            _LOADED[digest], _PATHS[digest] = str(lib), lib
        except _FAILURES as exc:
            _warn(name, exc)
            _LOADED[digest] = None
        return _LOADED[digest]


def _warn(name, exc):
    text = (getattr(exc, "stderr", None) or str(exc)).strip().splitlines()
    _log.warning("native code for %s not available (%s); using CasADi's VM", name,
                 text[-1] if text else type(exc).__name__)


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock on `path` between processes, held for the block (the kernel
    releases it if this process dies: no stale lock)."""
    try:
        import fcntl
    except ImportError:   # pragma: no cover - not POSIX: the atomic rename still holds
        yield
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)   # closing releases the lock


def _compile(fns, lib: Path, cc):
    """Unless another process has meanwhile: C source by CasADi's code generator, compiled
    in a temporary folder and moved into place atomically (a reader finds either no file
    or a whole one). `fns`: a list of functions, or a callable that returns them."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    with _file_lock(lib.with_suffix(".lock")):
        if lib.exists():   # compiled by another process while this one waited
            return
        fns = list(fns() if callable(fns) else fns)
        print(f"pilotbdft: compiling {lib.name} (native code, once per machine; kept in "
              f"{lib.parent})", file=sys.stderr, flush=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            gen = ca.CodeGenerator(f"{lib.stem.rsplit('_', 1)[0]}.c", {"with_header": False})
            for f in fns:
                gen.add(f)
            src = gen.generate(tmp + os.sep)
            out = Path(tmp) / lib.name
            _run_compiler([cc, *FLAGS, src, "-o", str(out)])
            os.replace(out, lib)


def _run_compiler(cmd, timeout=TIMEOUT_S):
    """Run the compiler command `cmd` in a process group of its own and wait for it. On
    a timeout, a pending Ctrl-C (`interrupt.check`, also on another thread) or any other
    exception while waiting, the whole group (the driver gcc and its cc1, as) is killed
    before the error is raised. Its messages go to a file: a pipe could fill and stall it."""
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=err, process_group=0)
        try:
            _wait(proc, cmd, timeout)
        except BaseException:
            _kill_group(proc)
            raise
        if proc.returncode:
            err.seek(0)
            raise subprocess.CalledProcessError(proc.returncode, cmd,
                                                stderr=err.read().decode(errors="replace"))


def _wait(proc, cmd, timeout):
    """Wait for proc, looking at the clock and for Ctrl-C ten times a second."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return proc.wait(timeout=0.1)
        except subprocess.TimeoutExpired:
            if time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(cmd, timeout) from None
            interrupt.check()


def _kill_group(proc):
    """SIGKILL to the compiler's process group (what is left of it), then reap the driver."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
