"""Hashes of the package's own source, for cache keys.

A cached result is reused only while the code that computed it is unchanged: the key of a
job's cache holds the hash of the job module's source and of every pilotbdft module it
imports, directly or through others (statically, including imports inside functions and the
lazily exported modules of a package it imports). No revision number is bumped by hand.

What each file imports is read from its syntax tree once per process, and kept between
processes in the documented cache (``_cache.cache_folder("code")``, one
JSON file keyed by the sha256 of each file's name and bytes), so that a new process reads
the ~130 files and hashes them instead of parsing them (0.44 s -> ~0.02 s, measured with
benchmarks/cold_process.py); a file whose bytes change is parsed again.
"""
from __future__ import annotations

import ast
import functools
import hashlib
import json
import threading
from pathlib import Path

from pilotbdft._cache import cache_folder

__all__ = ["source_hash", "source_closure"]

_ROOT = Path(__file__).resolve().parent


def _file(module: str, root: Path = _ROOT) -> Path | None:
    parts = module.split(".")
    if parts[0] != "pilotbdft" or not all(part.isidentifier() for part in parts):
        return None   # not a module name ("pilotbdft.jobs." in an f-string, a path)
    base = root.joinpath(*parts[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _lazy_table(tree: ast.Module, package: str) -> dict:
    """A package's lazily exported names: {name: module}, from its dict literals of the
    `lazy_exports` form ("module", or ("module", "attribute"); relative to the package)."""
    table = {}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Dict):
            continue
        for key, value in zip(node.keys, node.values):
            target = value.elts[0] if isinstance(value, ast.Tuple) and value.elts else value
            if isinstance(key, ast.Constant) and isinstance(target, ast.Constant) \
                    and isinstance(target.value, str):
                where = target.value
                table[key.value] = where if where.startswith("pilotbdft") else f"{package}.{where}"
    return table


def _imports(tree: ast.Module, module: str, is_package: bool) -> set:
    """(module, name) pairs that `tree` imports: name is None for a whole module (`import
    m`, or "pilotbdft.m" named as a string outside a package's lazy table), else the name
    taken `from` it."""
    package = module if is_package else module.rpartition(".")[0]
    pairs = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            pairs.update((a.name, None) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            pairs.update((base, a.name) for a in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and node.value.startswith("pilotbdft.") and not is_package:
            pairs.add((node.value, None))
    return pairs


def _needed(pairs: set, find) -> set:
    """The (module, names) to read for these imports: `from p import n` needs the module
    p.n if there is one, else p itself and, if p exports n lazily, the module behind n.
    `find(module)` is its file or None."""
    needed = set()
    for base, name in pairs:
        if name is not None and find(f"{base}.{name}"):
            needed.add((f"{base}.{name}", None))
        elif find(base):
            needed.add((base, name))
    return needed


# {sha256 of name and bytes: (imports, lazy table)}: read from the cache file when first
# needed, written back (atomically) when a closure parsed a file not in it
_PARSED: dict = {}
_STATE = {"loaded": False, "new": False}
_LOCK = threading.Lock()
_CACHE_VERSION = "1"   # bump when _imports or _lazy_table change what they return
_CACHE_MAX = 4000      # entries kept; beyond, only those of this process


def _cache_file() -> Path:
    return cache_folder("code") / f"imports-v{_CACHE_VERSION}.json"


def _load_cache():
    if _STATE["loaded"]:
        return
    _STATE["loaded"] = True
    try:
        stored = json.loads(_cache_file().read_text())
    except (OSError, ValueError):
        return   # no cache yet, or one cut short: parsed again and rewritten
    for digest, (pairs, table) in stored.items() if isinstance(stored, dict) else ():
        _PARSED.setdefault(digest, ({(b, n) for b, n in pairs}, dict(table)))


def _save_cache(used):
    if not _STATE["new"]:
        return
    _STATE["new"] = False
    entries = _PARSED if len(_PARSED) <= _CACHE_MAX else {k: _PARSED[k] for k in used}
    text = json.dumps({k: [sorted(p, key=str), t] for k, (p, t) in entries.items()})
    from pilotbdft.io.files import atomic_text
    try:
        atomic_text(_cache_file(), text)   # renamed into place; removed if cut short
    except OSError:
        pass   # a cache that cannot be written costs the parse again, nothing else


def _parse(name: str, path: Path, data: bytes, used: set) -> tuple:
    """(imports, lazy table) of module `name` whose file holds `data`."""
    is_package = path.name == "__init__.py"
    digest = hashlib.sha256(f"{name}\0{is_package}\0".encode() + data).hexdigest()
    used.add(digest)
    hit = _PARSED.get(digest)
    if hit is None:
        tree = ast.parse(data, filename=str(path))
        hit = _PARSED[digest] = (_imports(tree, name, is_package),
                                 _lazy_table(tree, name) if is_package else {})
        _STATE["new"] = True
    return hit


def source_closure(module: str, root: Path = _ROOT) -> list:
    """The pilotbdft modules whose source decides what `module` computes.

    A package's lazily exported modules count only for the names taken from it (all of
    them for a plain ``import package``); a parent package that Python runs on the way to
    a submodule does not count, as it only defines lazy names.

    Parameters
    ----------
    module : str
        A dotted module name under ``pilotbdft``.
    root : pathlib.Path, optional
        The package folder to read (default: this installed package).

    Returns
    -------
    list of str
        `module` and every pilotbdft module it imports, directly or transitively, sorted.

    Examples
    --------
    >>> closure = source_closure("pilotbdft.io.store")
    >>> "pilotbdft.io.store" in closure, "pilotbdft.jobs.bdft" in closure
    (True, False)
    """
    if _file(module, root) is None:
        raise ValueError(f"{module}: not a module of pilotbdft")
    with _LOCK:
        _load_cache()
        read, used = _closure(module, root)
        _save_cache(used)
    return sorted(read)


def _closure(module, root):
    read, lazy_done, todo, used = {}, set(), [(module, None)], set()
    find = functools.lru_cache(maxsize=None)(lambda name: _file(name, root))   # this walk's
    while todo:
        name, wanted = todo.pop()
        path = find(name)
        if name not in read:
            pairs, read[name] = _parse(name, path, path.read_bytes(), used)
            todo.extend(_needed(pairs, find))
        table = read[name]
        targets = table.values() if wanted is None else [table.get(wanted)]
        for target in targets:
            if target and (target, None) not in lazy_done and find(target):
                lazy_done.add((target, None))
                todo.append((target, None))
    return read, used


@functools.lru_cache(maxsize=None)
def _hash(module: str, root: Path) -> str:
    h = hashlib.sha256()
    for name in source_closure(module, root):
        h.update(name.encode() + b"\0" + _file(name, root).read_bytes() + b"\0")
    return h.hexdigest()


def source_hash(module: str, root: Path = _ROOT) -> str:
    """SHA-256 (hex) of the source of `module` and of every pilotbdft module it imports.

    Parameters
    ----------
    module : str
        A dotted module name under ``pilotbdft``, usually a job's ``__name__``.
    root : pathlib.Path, optional
        The package folder to read (default: this installed package).

    Returns
    -------
    str
        64 hex digits; they change when any byte of that source changes.

    Examples
    --------
    >>> len(source_hash("pilotbdft.io.store"))
    64
    """
    return _hash(module, Path(root).resolve())
