"""Native code for CasADi functions: compiled once per machine, cached on disk.

CasADi's virtual machine evaluates the pilot's right-hand side at 16 instants in ~1.1 ms;
the same function compiled by the system C compiler (-O1) takes ~0.5 ms, with identical
results (the same operations in the same order; benchmarks/periodic.py). Compiling takes a
few seconds, so the shared library is kept in the user's cache folder
(`PILOTBDFT_CACHE_DIR`, else `$XDG_CACHE_HOME/pilotbdft`, else `~/.cache/pilotbdft`), named
by a hash of the function's serialized form, CasADi's version, the compiler and the
optimisation level: a later process that needs the same function loads it in milliseconds, and any
change to the model gives another file. Without a C compiler, if compiling fails, or with
`PILOTBDFT_NATIVE=0`, the function itself is returned: slower, never different.

Compilation runs in the calling process when a function is first needed, never in the
background: a line on stderr says what is compiled and where it is kept, another every
10 s while it runs and one when it is done. The compiler runs in a process group of its
own, killed as a whole (gcc and cc1) on a timeout, Ctrl-C or any error. Processes that
need the same library at the same time take turns on a lock file (`fcntl.flock`, released
by the kernel if a holder dies): one compiles, the others then load its file. Threads of
one process that need different libraries compile them at the same time.

Two optimisation levels. A library whose generated source is over 1 MB (the pilot's full
Jacobian, 2.4 MB; the optimiser's CVODES adjoint library, 4.5 MB) is compiled at -O0 on
first need: 4.1 s and 7.7 s on a 2-core machine, against 9.5 s and 24.7 s at -O1
(benchmarks/README.md, 2026-12-24, idle). Smaller ones compile at -O1. -O0 costs run time:
one a0 optimisation takes ~1.6x the CPU with the adjoint library at -O0 as at -O1, and
~1.4x with only its Jacobian jacF at -O0 (`benchmarks/native_levels.py --runtime`).
`pilotbdft compile` (`jobs.compile`, inside `compiling()`) builds every library at -O1; a
process loads the -O1 file when there is one, else the -O0 file. So a first run finishes
what it starts, and no later run stays on CasADi's VM.

`native_library` puts several functions into one library, where `ca.external(name, path)`
finds each by name: an integrator built on an external oracle asks it (by name) for the
functions it derives, so the oracle's derivatives can be native too. Each function of such
a library is a C file of its own, compiled (`-c`) at the same time as the others, up to
one compiler per core, largest first, and the objects are linked into the one library.
The adjoint library's largest function, the Jacobian `jacF` (2.7 of its 4.5 MB), bounds
that compile; CVODES needs it native (without it CasADi derives it from the adjoint
function: slower, and the optimiser ends elsewhere; `benchmarks/native_levels.py`).

`beside(libraries)` compiles functions (or `Library` specs, named and keyed as
`native_library` names and keys them) on threads beside other work; a request for one of
them before its compiler ends gets the function itself (CasADi's VM, same numbers)
instead of waiting, and the end of the block waits for the compilers.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Callable, NamedTuple

import casadi as ca

from pilotbdft._cache import cache_folder
from pilotbdft.analysis._compilers import SHARED, commands, compile_library

__all__ = ["native", "native_library", "Library", "beside", "cache_dir", "compiling", "libraries"]

OPTIMISED = ("-O1",)   # small functions, and everything `pilotbdft compile` builds
QUICK = ("-O0",)       # large sources compiled on first need (see the module docstring)
LARGE_SOURCE_BYTES = 1_000_000   # a library over this compiles at -O0 on first need
BESIDE_NICENESS = 10   # compilers started by `beside` yield the CPU to the work they run beside
_LOCK = threading.RLock()
_LOADED: dict = {}     # library file -> the external function loaded from it
_PATHS: dict = {}      # file name -> the library file in use
_BUILDING: dict = {}   # library file -> the lock of the threads that need it
_FAILED: set = set()   # libraries whose compilation failed in this process
_BESIDE: set = set()   # libraries compiling on a thread of `beside`
_EAGER = [0]   # > 0 inside compiling(): build the optimised level of every library
_log = logging.getLogger(__name__)
_FAILURES = (OSError, RuntimeError, subprocess.SubprocessError)


def cache_dir() -> Path:
    """Where compiled functions are kept (created on first use): the cache's ``native``."""
    return cache_folder("native")


class Library(NamedTuple):
    """A native library to build: what `native_library` takes, as one value.

    Attributes
    ----------
    name : str
        The library's name (the start of its file name).
    key : str
        Text that determines its functions (hashed into the file name).
    functions : callable
        Returns the functions; called only when the library is compiled.

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("twice", [x], [2 * x])
    >>> Library.of(f).name, Library.of(f).key == f.serialize()
    ('twice', True)
    """
    name: str
    key: str
    functions: Callable[[], list]

    @classmethod
    def of(cls, fn: ca.Function) -> "Library":
        """The library of one function, keyed by its serialized form (as `native` keys it).

        Parameters
        ----------
        fn : casadi.Function

        Returns
        -------
        Library

        Examples
        --------
        >>> import casadi as ca
        >>> x = ca.SX.sym("x")
        >>> Library.of(ca.Function("neg", [x], [-x])).name
        'neg'
        """
        return cls(fn.name(), fn.serialize(), lambda: [fn])


def _compiler():
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


@contextlib.contextmanager
def compiling():
    """Compile every native function requested in the block at the optimised level, also
    those whose large source a first need compiled at the quick level.

    Returns
    -------
    context manager
        Process-wide while it is open (for the `pilotbdft compile` command).

    Examples
    --------
    >>> import casadi as ca
    >>> from pilotbdft.analysis import native
    >>> x = ca.SX.sym("x")
    >>> with native.compiling():   # at the optimised level, kept in cache_dir()
    ...     g = native.native(ca.Function("square", [x], [x * x]))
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


def _key(text, cc, level):
    return hashlib.sha256("\n".join([text, ca.__version__, cc, *level, *SHARED]).encode()).hexdigest()[:24]


def _paths(name, text, cc):
    """The library files of `name` at the optimised and at the quick level, in that order."""
    return [cache_dir() / f"{name}_{_key(text, cc, level)}.so" for level in (OPTIMISED, QUICK)]


def _thread_lock(path):
    with _LOCK:
        return _BUILDING.setdefault(path, threading.Lock())


def _library(name, text, functions, later=None):
    """The cached library of `name` (keyed by `text`), compiled now if missing (or, inside
    `compiling()`, if it exists only at the quick level); None when native code is off or
    compiling fails. Threads of a process share each library; different libraries compile
    concurrently. With a list `later`, the source is generated now but compiled on a
    thread appended to it, and None is returned; so is it to a request while that thread
    runs (the caller uses the function itself: the same numbers, on CasADi's VM)."""
    cc = _compiler()
    if os.environ.get("PILOTBDFT_NATIVE", "1") == "0" or cc is None:
        return None
    best, quick = _paths(name, text, cc)
    upgrade = bool(_EAGER[0])
    lock = _thread_lock(best)
    if not lock.acquire(blocking=later is not None or best not in _BESIDE):
        return None   # compiled by `beside`: this process uses the function itself
    try:
        hit = next((f for f in ((best,) if upgrade else (best, quick)) if f in _PATHS.values()), None)
        if hit is not None or best in _FAILED:
            return hit
        with contextlib.ExitStack() as held:   # the lock file and the temporary folder
            build = _generate(held, functions, best, quick, cc, upgrade)
            if isinstance(build, Path):   # found, compiled by another process
                return _found(build)
            if later is None:
                return _found(build())
            thread = threading.Thread(target=_build_then_release, name=f"compile {name}",
                                      args=(build, held.pop_all(), lock, name, best))
            later.append(thread)
            with _LOCK:
                _BESIDE.add(best)
            lock = None   # released by the thread
            thread.start()
            return None
    except _FAILURES as exc:
        _failed(name, best, exc)
        return None
    finally:
        if lock is not None:
            lock.release()


def _found(lib):
    with _LOCK:
        _PATHS[lib.name] = lib
    return lib


def _failed(name, best, exc):
    _warn(name, exc)
    _FAILED.add(best)   # not tried again in this process


def _build_then_release(build, held, lock, name, best):
    """A compiler run on a thread of its own (`beside`), at a lower CPU priority, so that
    the work beside it keeps its cores; a Ctrl-C ends it quietly (the main thread reports
    it)."""
    try:
        _found(build(nice=BESIDE_NICENESS))
    except _FAILURES as exc:
        _failed(name, best, exc)
    except KeyboardInterrupt:
        _FAILED.add(best)
    finally:
        held.close()
        with _LOCK:
            _BESIDE.discard(best)
        lock.release()


@contextlib.contextmanager
def beside(libraries):
    """Compile those of `libraries` that are not in the cache on threads of this process
    while the block runs: their C sources are generated at once, in this thread, and the
    compiler runs beside the block's work, at a lower CPU priority. `native(f)` while f's
    compiler runs does not wait for it: it returns f itself (the same numbers on CasADi's
    VM; on the pilot's sweep that costs ~0.5 s, the compile 4-5 s of CPU). The end of the
    block waits for every compiler, so none outlives it (a Ctrl-C ends them at once), and
    later processes load the libraries.

    Parameters
    ----------
    libraries : sequence of casadi.Function or Library
        Functions the block (or what follows it) will ask `native` for, or libraries it
        will ask `native_library` for.

    Returns
    -------
    context manager

    Examples
    --------
    >>> import casadi as ca
    >>> from pilotbdft.analysis import native
    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("fourth", [x], [x ** 4])
    >>> with native.beside([f]):
    ...     pass                      # other work, while f compiles
    >>> float(native.native(f)(2.0))
    16.0
    """
    threads = []
    for lib in libraries:
        lib = lib if isinstance(lib, Library) else Library.of(lib)
        _library(lib.name, lib.key, lib.functions, later=threads)
    try:
        yield
    finally:
        for thread in threads:
            thread.join()


def native(fn: ca.Function) -> ca.Function:
    """`fn` as native code (see the module docstring): loaded from the cache, compiled
    first if it is not there; `fn` itself when native code is off or compiling fails.

    Parameters
    ----------
    fn : casadi.Function
        An SX function (its serialized form names the library).

    Returns
    -------
    casadi.Function
        An external function with the same inputs and outputs, or `fn`.

    Examples
    --------
    >>> import casadi as ca
    >>> from pilotbdft.analysis import native
    >>> x = ca.SX.sym("x")
    >>> g = native.native(ca.Function("cube", [x], [x ** 3]))
    >>> float(g(2.0))
    8.0
    """
    lib = _library(*Library.of(fn))
    if lib is None:
        return fn
    with _LOCK:
        loaded = _LOADED.get(lib)
        if loaded is None:
            loaded = _LOADED[lib] = ca.external(fn.name(), str(lib))
        return loaded


def native_library(name: str, key: str, functions):
    """The path of a shared library holding the CasADi functions `functions()` returns
    (each under its own name, for `casadi.external(name, path)`), compiled first if it is
    not in the cache.

    Parameters
    ----------
    name : str
        The library's name (the start of its file name).
    key : str
        Text that determines the functions (e.g. the serialized function they all derive
        from); the file is named by its hash with CasADi's version, the compiler and the
        optimisation level.
    functions : callable
        Returns the functions; called only when the library is compiled.

    Returns
    -------
    str or None
        The library's path; None when native code is off or compiling fails.

    Examples
    --------
    >>> import casadi as ca
    >>> from pilotbdft.analysis import native
    >>> x = ca.SX.sym("x")
    >>> path = native.native_library("pair", "x^2 and x^3", lambda: [
    ...     ca.Function("sq", [x], [x ** 2]), ca.Function("cu", [x], [x ** 3])])
    >>> float(ca.external("cu", path)(2.0)) if path else 8.0
    8.0
    """
    lib = _library(name, key, functions)
    return None if lib is None else str(lib)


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


def _generate(held, fns, best: Path, quick: Path, cc, upgrade=False):
    """Under the lock file of `best` (entered on `held`): the file to load, when `best`
    (optimised) or, unless `upgrade`, `quick` exists (another process may have compiled it
    while this one waited); else a callable that compiles the C sources generated now by
    CasADi's code generator (in a temporary folder on `held`) into the file to load."""
    best.parent.mkdir(parents=True, exist_ok=True)
    held.enter_context(_file_lock(best.with_suffix(".lock")))
    if best.exists() or (quick.exists() and not upgrade):
        return best if best.exists() else quick
    tmp = held.enter_context(tempfile.TemporaryDirectory(dir=best.parent))
    srcs = _sources(list(fns()), best.stem.rsplit("_", 1)[0], tmp)
    size = sum(os.path.getsize(src) for src in srcs)
    lib, level = (quick, QUICK) if size > LARGE_SOURCE_BYTES and not upgrade else (best, OPTIMISED)
    files = f" in {len(srcs)} files" if len(srcs) > 1 else ""
    print(f"pilotbdft: compiling {lib.name} ({size / 1e6:.1f} MB of C{files} at {level[0]}; "
          f"native code, once per machine; kept in {lib.parent})", file=sys.stderr, flush=True)
    return functools.partial(compile_library, commands(cc, level, srcs, Path(tmp) / lib.name),
                             Path(tmp) / lib.name, lib)


def _sources(fns, stem, folder):
    """The C sources of `fns`, largest first: one file for one function, else one file
    per function (translation units compiled at the same time and linked into one
    library, where each function keeps its exported name; CasADi's helpers and the
    functions' bodies are `static`, private to their file)."""
    groups = [fns] if len(fns) == 1 else [[f] for f in fns]
    srcs = []
    for i, group in enumerate(groups):
        gen = ca.CodeGenerator(stem if len(groups) == 1 else f"{stem}_{i}", {"with_header": False})
        for f in group:
            gen.add(f)
        srcs.append(gen.generate(folder + os.sep))
    return sorted(srcs, key=os.path.getsize, reverse=True)
