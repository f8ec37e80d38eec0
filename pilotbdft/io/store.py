"""The result store: one embedded, transactional SQLite database per output folder.

Every finished unit of work (one frequency of one setting, one optimiser result, one pilot)
is one row, committed in one transaction together with its arrays, under a key that is the
content hash of everything that determined it (`inputs_hash`). A crash at any instant
loses at most the unit in progress: SQLite's write-ahead log is checksummed, and a torn
transaction is discarded when the database is next opened. Two processes may write to
one store at once (WAL mode, a busy timeout); the first commit of a key wins and the
second is dropped, so identical work is never stored twice.

Why SQLite and not Zarr: units are small (a fit row and a 129-value spectrum) and many, and
what must be atomic is the pair row + arrays; SQLite commits both in one transaction, is in
the standard library, and survives SIGKILL at any byte. See docs/results.md.

    store = Store(out / STORE_NAME)
    key = inputs_hash(kind="bdft", model=file_digest(path), freq=2.0, a0=a0)
    hit = store.get(key)                       # None, or Unit(record, arrays, provenance)
    store.put(key, {"gain": 0.1}, {"spectrum": amp}, kind="bdft")
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Store", "StoreError", "Unit", "inputs_hash", "file_digest", "STORE_NAME",
           "SCHEMA_VERSION"]

STORE_NAME = "results.sqlite"
SCHEMA_VERSION = 1
_SCHEMA = """
CREATE TABLE IF NOT EXISTS units (
    key TEXT PRIMARY KEY, kind TEXT NOT NULL, record TEXT NOT NULL,
    inputs_hash TEXT NOT NULL, version TEXT NOT NULL, created TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS arrays (
    key TEXT NOT NULL REFERENCES units(key) ON DELETE CASCADE, name TEXT NOT NULL,
    dtype TEXT NOT NULL, shape TEXT NOT NULL, data BLOB NOT NULL, PRIMARY KEY (key, name));
CREATE INDEX IF NOT EXISTS units_kind ON units(kind);
"""


class StoreError(Exception):
    """The store file cannot be used (not a database, wrong schema, not writable)."""


@dataclass(frozen=True)
class Unit:
    """One stored unit: its JSON record, its named arrays and its provenance."""
    record: dict
    arrays: dict
    provenance: dict


def _canonical(o):
    if isinstance(o, np.ndarray):
        return {"__ndarray__": o.dtype.str, "shape": list(o.shape), "values": o.ravel().tolist()}
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"inputs_hash: cannot hash a {type(o).__name__}; pass its content")


def inputs_hash(**inputs) -> str:
    """SHA-256 (hex) of the inputs as canonical JSON: keys sorted, floats exact (shortest
    round-trip repr), arrays with dtype and shape. Objects without a canonical form are
    refused (their str() could hold a memory address and make keys unstable)."""
    blob = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=_canonical)
    return hashlib.sha256(blob.encode()).hexdigest()


def file_digest(path) -> str:
    """SHA-256 (hex) of a file's bytes: data files enter keys by content, not by name. A
    folder (a Zarr store) by the relative names and bytes of every file in it."""
    h = hashlib.sha256()
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        if f != path:
            h.update(f.relative_to(path).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


class Store:
    """A result store in one SQLite file (created on first use). Thread-safe; several
    processes may share one file."""

    def __init__(self, path, timeout: float = 60.0):
        self.path = Path(path)
        if self.path.is_dir():
            raise StoreError(f"{self.path}: is a directory, not a result store")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None,
                                       check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")   # atomic; see docs/results.md
            self._db.execute("PRAGMA foreign_keys=ON")
            version = self._db.execute("PRAGMA user_version").fetchone()[0]
            if version not in (0, SCHEMA_VERSION):
                raise StoreError(f"{self.path}: result store schema {version}, this version "
                                 f"reads {SCHEMA_VERSION}; move it away to start fresh")
            if version == 0:
                self._db.executescript("BEGIN IMMEDIATE;" + _SCHEMA +
                                       f"PRAGMA user_version={SCHEMA_VERSION}; COMMIT;")
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a usable result store ({exc}); move it away "
                             "to start fresh") from None
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot open the result store ({exc})") from None
        self._lock = threading.Lock()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Close the connection (committed units are already on disk)."""
        self._db.close()

    def _query(self, sql, params=()):
        try:
            with self._lock:
                return self._db.execute(sql, params).fetchall()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: result store unreadable ({exc})") from None

    def __contains__(self, key) -> bool:
        return bool(self._query("SELECT 1 FROM units WHERE key = ?", (key,)))

    def get(self, key):
        """The Unit stored under key, or None."""
        rows = self._query("SELECT record, inputs_hash, version, created, kind FROM units "
                           "WHERE key = ?", (key,))
        if not rows:
            return None
        record, ih, version, created, kind = rows[0]
        arrays = {name: np.frombuffer(data, dtype=np.dtype(dtype)).reshape(json.loads(shape)).copy()
                  for name, dtype, shape, data in self._query(
                      "SELECT name, dtype, shape, data FROM arrays WHERE key = ?", (key,))}
        return Unit(json.loads(record), arrays,
                    {"inputs_hash": ih, "version": version, "created": created, "kind": kind})

    def put(self, key, record: dict, arrays: dict | None = None, kind: str = "unit",
            inputs: str | None = None) -> bool:
        """Commit record + arrays under key in one transaction; False if the key was
        already stored (by this or another process: the first commit wins)."""
        from pilotbdft import __version__
        text = json.dumps(record, sort_keys=True, default=_canonical)
        blobs = [(key, name, a.dtype.str, json.dumps(list(a.shape)), a.tobytes())
                 for name, a in ((n, np.ascontiguousarray(v)) for n, v in (arrays or {}).items())]
        created = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        try:
            with self._lock:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    if self._db.execute("SELECT 1 FROM units WHERE key = ?", (key,)).fetchone():
                        self._db.execute("ROLLBACK")
                        return False
                    self._db.execute("INSERT INTO units VALUES (?, ?, ?, ?, ?, ?)",
                                     (key, kind, text, inputs or key, __version__, created))
                    self._db.executemany("INSERT INTO arrays VALUES (?, ?, ?, ?, ?)", blobs)
                    self._db.execute("COMMIT")
                except BaseException:
                    if self._db.in_transaction:
                        self._db.execute("ROLLBACK")
                    raise
        except sqlite3.OperationalError as exc:
            raise StoreError(f"{self.path}: cannot write the result store ({exc})") from None
        return True

    def keys(self, kind: str | None = None) -> list:
        """Keys of all stored units (of one kind)."""
        if kind is None:
            return [r[0] for r in self._query("SELECT key FROM units ORDER BY key")]
        return [r[0] for r in self._query("SELECT key FROM units WHERE kind = ? ORDER BY key",
                                          (kind,))]

    def delete(self, key) -> None:
        """Remove one unit (and its arrays)."""
        with self._lock:
            self._db.execute("DELETE FROM units WHERE key = ?", (key,))

    def check(self) -> None:
        """Raise StoreError unless SQLite's integrity check passes."""
        result = self._query("PRAGMA integrity_check")
        if result != [("ok",)]:
            raise StoreError(f"{self.path}: integrity check failed: {result[:3]}")
