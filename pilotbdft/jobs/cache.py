"""The documented cache: what each of its folders holds, how large it is, and clearing it.

Everything pilotbdft keeps outside an output folder lives below one root, one folder per
kind (`pilotbdft._cache`: `cache_root`, `FOLDERS`). Only the folders named in `FOLDERS` are
ever removed: a root that points at a folder holding other things (a mistyped
`PILOTBDFT_CACHE_DIR`) loses nothing else.
"""
from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

from pilotbdft._cache import FOLDERS, cache_root

__all__ = ["FOLDERS", "CacheFolder", "cache_root", "run_cache"]

@dataclasses.dataclass(frozen=True)
class CacheFolder:
    """One folder of the cache.

    Attributes
    ----------
    name : str
        The folder's name below the root.
    path : pathlib.Path
        Where it is.
    files : int
        Files in it (at any depth).
    bytes : int
        Their total size, bytes.
    holds : str
        What it holds; "(not a folder of pilotbdft: never cleared)" for others below the root.
    """
    name: str
    path: Path
    files: int
    bytes: int
    holds: str


def _folder(path: Path) -> CacheFolder:
    files = [f for f in path.rglob("*") if f.is_file()] if path.is_dir() else []
    size = 0
    for f in files:
        try:
            size += f.stat().st_size
        except OSError:   # removed meanwhile by another process
            pass
    holds = FOLDERS.get(path.name, "(not a folder of pilotbdft: never cleared)")
    return CacheFolder(path.name, path, len(files), size, holds)


def run_cache(clear=()) -> list:
    """The cache's folders, after removing those named in `clear`.

    Parameters
    ----------
    clear : sequence of str
        Folders to remove: names from `FOLDERS`, or ``"all"`` for every one of them.
        Do not clear ``native`` while another pilotbdft process runs: it may compile a
        library again that it was waiting for.

    Returns
    -------
    list of CacheFolder
        Every folder of `FOLDERS` (present or not: then 0 files) and any other folder below
        the root, as they are after the clearing.

    Raises
    ------
    ValueError
        A name in `clear` that is not a folder of the cache (nothing is removed then).

    Examples
    --------
    >>> import os, tempfile
    >>> before = os.environ.get("PILOTBDFT_CACHE_DIR")
    >>> os.environ["PILOTBDFT_CACHE_DIR"] = tempfile.mkdtemp()
    >>> (cache_root() / "steady").mkdir()
    >>> _ = (cache_root() / "steady" / "a.npz").write_bytes(b"12345")
    >>> [(f.files, f.bytes) for f in run_cache() if f.name == "steady"]
    [(1, 5)]
    >>> [(f.files, f.bytes) for f in run_cache(["steady"]) if f.name == "steady"]
    [(0, 0)]
    >>> _ = os.environ.pop("PILOTBDFT_CACHE_DIR") if before is None else os.environ.update(
    ...     PILOTBDFT_CACHE_DIR=before)
    """
    names = list(FOLDERS) if "all" in clear else list(clear)
    unknown = [n for n in names if n not in FOLDERS]
    if unknown:
        raise ValueError(f"not a folder of the cache: {', '.join(unknown)} "
                         f"(choose from {', '.join(FOLDERS)}, or all)")
    root = cache_root()
    for name in names:
        path = root / name
        if path.is_symlink():   # a folder shared from elsewhere: only the link is removed
            path.unlink()
        elif path.is_dir():
            shutil.rmtree(path)
    others = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in FOLDERS) \
        if root.is_dir() else []
    return [_folder(root / name) for name in [*FOLDERS, *others]]
