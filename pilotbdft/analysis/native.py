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

`wait=False` is for functions whose compilation costs more than a run saves (the pilot's
full Jacobian: 13.7 s at -O1 for 3.2x faster evaluations): the function itself is returned
now and a detached, low-priority process compiles it for the next run on this machine.

`native_library` puts several functions into one library, where `ca.external(name, path)`
finds each by name: an integrator built on an external oracle asks it (by name) for the
functions it derives, so the oracle's derivatives can be native too.
"""
from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import casadi as ca

__all__ = ["native", "native_library", "cache_dir"]

FLAGS = ("-O1", "-shared", "-fPIC")
_LOCK = threading.Lock()
_LOADED: dict = {}
_PENDING = ".pending"   # marks a compilation under way in another process
_MANY = "several functions\n"   # heads a marker that holds several (native_library)
_log = logging.getLogger(__name__)


def cache_dir() -> Path:
    """Where compiled functions are kept (created on first use)."""
    root = os.environ.get("PILOTBDFT_CACHE_DIR")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "pilotbdft")
    return Path(root) / "native"


def _compiler():
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def native(fn: ca.Function, wait=True) -> ca.Function:
    """fn as native code (see the module docstring), or fn itself when that is not
    possible (or, with wait=False, not yet). Thread-safe: concurrent callers share one
    compilation."""
    cc = _compiler()
    if os.environ.get("PILOTBDFT_NATIVE", "1") == "0" or cc is None:
        return fn
    key = hashlib.sha256("\n".join([fn.serialize(), ca.__version__, cc, *FLAGS]).encode())
    key = key.hexdigest()[:24]
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        lib = cache_dir() / f"{fn.name()}_{key}.so"
        try:
            if not lib.exists() and not wait:
                _compile_later(fn, lib, cc)
                return fn
            if not lib.exists():
                _compile(fn, lib, cc)
            _LOADED[key] = ca.external(fn.name(), str(lib))
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            _log.warning("native code for %s not available (%s); using CasADi's VM",
                         fn.name(), str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            _LOADED[key] = fn
        return _LOADED[key]


def native_library(name: str, key: str, functions, wait=True):
    """The path of a shared library holding the CasADi functions `functions()` returns
    (each under its own name), or None when that is not possible (or, with wait=False,
    not yet: then a detached, low-priority process compiles it for the next run, one
    library of this `name` at a time). `key`: text that determines the functions (e.g. the
    serialized function they all derive from); the file is named by its hash with CasADi's
    version, the compiler and its flags, and kept like `native`'s. `functions` is called
    only when the library is compiled."""
    cc = _compiler()
    if os.environ.get("PILOTBDFT_NATIVE", "1") == "0" or cc is None:
        return None
    digest = hashlib.sha256("\n".join([key, ca.__version__, cc, *FLAGS]).encode()).hexdigest()[:24]
    with _LOCK:
        if digest in _LOADED:
            return _LOADED[digest]
        lib = cache_dir() / f"{name}_{digest}.so"
        path = str(lib) if lib.exists() else None
        try:
            if path is None and not wait:
                if not _under_way(name):   # one at a time: many new models, no storm
                    _compile_later(functions, lib, cc)
            elif path is None:
                _compile(functions(), lib, cc)
                path = str(lib)
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            _log.warning("native library %s not available (%s); using CasADi's VM", name,
                         str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        if path is not None or wait:
            _LOADED[digest] = path
        return path


def _under_way(name) -> bool:
    """Whether a library named name_* is being compiled (a marker younger than 30 min)."""
    for marker in cache_dir().glob(f"{name}_*{_PENDING}"):
        try:
            if time.time() - marker.stat().st_mtime < 1800:
                return True
        except OSError:
            pass
    return False


def _compile(fn, lib: Path, cc):
    """C source by CasADi's code generator, compiled in a temporary folder and moved into
    place atomically (a concurrent process finds either no file or a whole one)."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    fns = fn if isinstance(fn, (list, tuple)) else [fn]   # several: one library (native_library)
    _log.info("compiling %s to native code (once per machine): %s", fns[0].name(), lib)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        gen = ca.CodeGenerator(f"{lib.stem.rsplit('_', 1)[0]}.c", {"with_header": False})
        for f in fns:
            gen.add(f)
        src = gen.generate(tmp + os.sep)
        out = Path(tmp) / lib.name
        subprocess.run([cc, *FLAGS, src, "-o", str(out)], check=True, timeout=600,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        os.replace(out, lib)


def _compile_later(fn, lib: Path, cc):
    """Start a detached, low-priority process that compiles fn into lib (unless one is
    under way: a marker younger than 30 min); it outlives this process, which never waits."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    marker = lib.with_suffix(_PENDING)
    try:
        if time.time() - marker.stat().st_mtime < 1800:
            return
    except OSError:
        pass
    if isinstance(fn, ca.Function):
        marker.write_text(fn.serialize())
    else:   # native_library's builder of several functions: built now, packed together
        packer = ca.StringSerializer()
        packer.pack(list(fn()))
        marker.write_text(_MANY + packer.encode())
    subprocess.Popen([sys.executable, "-m", __name__, str(marker), str(lib), cc],
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True)


def _lowest_priority():
    """nice 19, and the same for this process's scheduling group: the detached process
    runs in a session of its own, and where the kernel groups sessions (autogroup, the
    Linux default), nice alone acts only inside the group. Measured on this machine: two
    nice-19 burners in new sessions slowed a foreground loop 1.5-2.4x (the first main job
    on an empty cache took 52 s instead of 23 s); with the group at 19 as well, 1.03x."""
    os.nice(19)
    try:
        with open("/proc/self/autogroup", "w") as f:
            f.write("19")
    except OSError:   # not Linux, or no autogroup: nice is all there is
        pass


def _main(argv):
    """python -m pilotbdft.analysis.native MARKER LIB CC: compile the function serialized
    in MARKER into LIB, at the lowest priority, then remove MARKER."""
    marker, lib, cc = Path(argv[0]), Path(argv[1]), argv[2]
    try:
        _lowest_priority()
        text = marker.read_text()
        if text.startswith(_MANY):   # several functions, packed by _compile_later
            fn = ca.StringDeserializer(text[len(_MANY):]).unpack()
        else:
            fn = ca.Function.deserialize(text)
        _compile(fn, lib, cc)
    finally:
        marker.unlink(missing_ok=True)


if __name__ == "__main__":
    _main(sys.argv[1:])
