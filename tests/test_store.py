"""The result store: exact round trips, one-transaction units, crash and concurrency safety."""
from __future__ import annotations

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from pilotbdft.io.store import Store, StoreError, file_digest, inputs_hash


def _unit(i):
    """A unit whose record and arrays are derived from i, so completeness is checkable."""
    rng = np.random.default_rng(i)
    return ({"i": i, "gain": float(rng.standard_normal()), "nan": float("nan")},
            {"spectrum": rng.standard_normal(129), "flags": np.arange(i % 5, dtype=np.int32)})


def _complete(store, i):
    rec, arrs = _unit(i)
    got = store.get(f"k{i}")
    assert got is not None
    assert got.record["i"] == i and got.record["gain"] == rec["gain"]
    assert np.isnan(got.record["nan"])
    assert set(got.arrays) == set(arrs)
    for name, a in arrs.items():
        assert got.arrays[name].dtype == a.dtype and got.arrays[name].tobytes() == a.tobytes()


def test_round_trip_is_bit_exact_with_provenance(tmp_path):
    from pilotbdft import __version__
    with Store(tmp_path / "r.sqlite") as s:
        for i in range(3):
            rec, arrs = _unit(i)
            assert s.put(f"k{i}", rec, arrs, kind="test")
        for i in range(3):
            _complete(s, i)
        assert s.get("missing") is None
        assert "k1" in s and "nope" not in s
        prov = s.get("k0").provenance
        assert prov["version"] == __version__ and prov["kind"] == "test"
        assert prov["inputs_hash"] == "k0" and prov["created"][:2] == "20"
        assert s.keys("test") == ["k0", "k1", "k2"] and s.keys("other") == []
    with Store(tmp_path / "r.sqlite") as s:   # reopened: the same bytes
        _complete(s, 2)
        s.check()


def test_first_commit_wins(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        assert s.put("k", {"v": 1}, {"a": np.ones(3)})
        assert not s.put("k", {"v": 2}, {"a": np.zeros(3)})
        assert s.get("k").record == {"v": 1} and s.get("k").arrays["a"].tolist() == [1, 1, 1]


def test_inputs_hash_is_canonical_and_sensitive():
    a = inputs_hash(x=1.0, arr=np.array([1.0, 2.0]), name="m")
    assert a == inputs_hash(name="m", arr=np.array([1.0, 2.0]), x=1.0)   # key order
    assert a != inputs_hash(x=1.0 + 1e-15, arr=np.array([1.0, 2.0]), name="m")
    assert a != inputs_hash(x=1.0, arr=np.array([1.0, 2.0], np.float32), name="m")
    assert a != inputs_hash(x=1.0, arr=np.array([[1.0, 2.0]]), name="m")   # shape
    assert inputs_hash(x=np.float64(0.5)) == inputs_hash(x=0.5)
    # the documented form: sha256 of sorted, compact JSON
    assert inputs_hash(b=2, a=0.1) == hashlib.sha256(b'{"a":0.1,"b":2}').hexdigest()
    with pytest.raises(TypeError):
        inputs_hash(obj=object())


def test_file_digest_is_content(tmp_path):
    p, q = tmp_path / "a.toml", tmp_path / "b.toml"
    p.write_bytes(b"x = 1\n")
    q.write_bytes(b"x = 1\n")
    assert file_digest(p) == file_digest(q) == hashlib.sha256(b"x = 1\n").hexdigest()


def test_unusable_files_are_named(tmp_path):
    bad = tmp_path / "junk.sqlite"
    bad.write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match="junk.sqlite"):
        Store(bad).get("k")
    with pytest.raises(StoreError, match="directory"):
        Store(tmp_path)
    con = sqlite3.connect(tmp_path / "future.sqlite")
    con.execute("PRAGMA user_version=99")
    con.close()
    with pytest.raises(StoreError, match="schema 99"):
        Store(tmp_path / "future.sqlite")


_WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {root!r})
    from tests.test_store import _unit
    from pilotbdft.io.store import Store
    s = Store(sys.argv[1])
    start, stop = int(sys.argv[2]), int(sys.argv[3])
    print("ready", flush=True)
    for i in range(start, stop):
        rec, arrs = _unit(i)
        s.put(f"k{{i}}", rec, arrs)
        print(i, flush=True)            # committed: the event the kill tests wait on
""")


def _writer(tmp_path, path, start, stop):
    script = tmp_path / "writer.py"
    script.write_text(_WRITER.format(root=os.getcwd()))
    return subprocess.Popen([sys.executable, str(script), str(path), str(start), str(stop)],
                            stdout=subprocess.PIPE, text=True)


@pytest.mark.parametrize("after", [1, 10, 60])
def test_sigkill_mid_write_keeps_every_committed_unit_whole(tmp_path, after):
    """SIGKILL once the writer reports `after` committed units (an event, not a delay:
    the kill lands while it writes the next ones, on a machine of any speed)."""
    path = tmp_path / "r.sqlite"
    w = _writer(tmp_path, path, 0, 100000)
    assert w.stdout.readline().strip() == "ready"
    for _ in range(after):
        assert w.stdout.readline().strip(), "the writer ended early"
    w.send_signal(signal.SIGKILL)
    w.wait()
    with Store(path) as s:
        s.check()
        keys = s.keys()
        assert keys, "the writer committed nothing before the kill"
        done = sorted(int(k[1:]) for k in keys)
        assert done == list(range(len(done)))   # in order, no gaps
        assert len(done) >= after               # every unit reported committed survived
        for i in done:
            _complete(s, i)


def _torn_log(tmp_path, offsets_of):
    """Cut the write-ahead log of one committed unit at the given byte offsets: on
    reopening, the unit is either absent or whole, and the units before it are intact."""
    path = tmp_path / "r.sqlite"
    s = Store(path)
    for i in range(3):
        s.put(f"k{i}", *_unit(i))
    s._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")   # units 0-2 in the main file
    s.put("k3", *_unit(3))                              # unit 3 only in the log
    db, wal = path.read_bytes(), (tmp_path / "r.sqlite-wal").read_bytes()
    s.close()
    assert len(wal) > 4096
    case = tmp_path / "case"
    case.mkdir()
    outcomes = set()
    for cut in offsets_of(len(wal)):
        (case / "r.sqlite").write_bytes(db)
        (case / "r.sqlite-wal").write_bytes(wal[:cut])
        (case / "r.sqlite-shm").unlink(missing_ok=True)
        with Store(case / "r.sqlite") as t:
            for i in range(3):
                _complete(t, i)
            if "k3" in t:
                _complete(t, 3)
                outcomes.add("whole")
            else:
                assert t.get("k3") is None
                outcomes.add("absent")
    assert outcomes == {"whole", "absent"}   # both sides of the commit point were exercised


FRAME = 24 + 4096   # WAL frame: header + one page (the store's default page size)


def test_torn_log_near_every_frame_boundary(tmp_path):
    """Every byte of the log header and of each frame header, every byte within 40 of a
    frame boundary, and a stride of 97 in between (the every-byte run is marked slow)."""
    def offsets(n):
        near = {b + d for b in range(32, n + 1, FRAME) for d in range(-40, 41)}
        return sorted({o for o in near | set(range(0, 64)) | set(range(0, n, 97)) | {n}
                       if 0 <= o <= n})
    _torn_log(tmp_path, offsets)


@pytest.mark.slow
def test_torn_log_at_every_byte_offset(tmp_path):
    _torn_log(tmp_path, lambda n: range(n + 1))


def test_two_writers_share_one_store(tmp_path):
    path = tmp_path / "r.sqlite"
    ws = [_writer(tmp_path, path, 0, 60), _writer(tmp_path, path, 30, 90)]
    for w in ws:
        assert w.wait(timeout=1800) == 0   # waits for the exit; 30 min only ends a hang
    with Store(path) as s:
        s.check()
        assert sorted(int(k[1:]) for k in s.keys()) == list(range(90))   # overlap stored once
        for i in range(90):
            _complete(s, i)
