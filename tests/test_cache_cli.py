"""`pilotbdft cache`: its sizes against a walk of the folder, and clearing only what is named."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pilotbdft.jobs.cache import FOLDERS, run_cache


def _cli(*argv, env):
    return subprocess.run([sys.executable, "-m", "pilotbdft", *argv], capture_output=True,
                          text=True, env=env, timeout=600)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache root with files of known sizes in two known folders and one foreign one."""
    root = tmp_path / "cache"
    sizes = {"steady/a.npz": 10, "steady/sub/b.npz": 32, "operating/c.npz": 7,
             "mine/keep.txt": 5, "notes.txt": 3}
    for rel, n in sizes.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(b"x" * n)
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(root))
    return root


def _walk(folder):
    files = [os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs]
    return len(files), sum(os.path.getsize(f) for f in files)


def test_sizes_are_those_of_a_walk(cache):
    got = {f.name: (f.files, f.bytes) for f in run_cache()}
    assert set(got) == set(FOLDERS) | {"mine"}
    for name, counted in got.items():
        assert counted == _walk(cache / name), name


def test_clear_removes_only_the_named_folders(cache):
    run_cache(["steady"])
    assert not (cache / "steady").exists()
    assert _walk(cache / "operating") == (1, 7)
    run_cache(["all"])
    assert not (cache / "operating").exists()
    # what pilotbdft did not put there stays
    assert (cache / "mine" / "keep.txt").read_bytes() == b"xxxxx"
    assert (cache / "notes.txt").exists()


def test_a_shared_folder_loses_its_link_not_its_files(cache, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "lib.so").write_bytes(b"so")
    (cache / "native").symlink_to(elsewhere, target_is_directory=True)
    assert [(f.files, f.bytes) for f in run_cache() if f.name == "native"] == [(1, 2)]
    run_cache(["native"])
    assert not (cache / "native").exists() and (elsewhere / "lib.so").exists()


def test_an_unknown_folder_is_refused_and_nothing_is_removed(cache):
    env = {**os.environ, "PILOTBDFT_CACHE_DIR": str(cache)}
    r = _cli("cache", "--clear", "steady,mine", env=env)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "mine" in r.stderr, r.stderr
    assert _walk(cache / "steady") == (2, 42)


def test_the_command_prints_the_walked_sizes_and_what_it_freed(cache):
    env = {**os.environ, "PILOTBDFT_CACHE_DIR": str(cache)}
    r = _cli("cache", "--clear", "steady", env=env)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "cleared steady: 42 B freed"
    rows = {line.split()[0]: line.split()[1:4] for line in lines[2:]}
    assert rows["operating"] == ["1", "files", "7"] and rows["steady"] == ["0", "files", "0"]
    assert rows["total"] == ["2", "files", "12"]   # operating 7 + mine 5 (the root's file is no folder)


@pytest.mark.slow
def test_a_cleared_cache_gives_the_same_bdft(tmp_path):
    """Clearing costs time only: the sweep after `cache --clear all` writes the same
    bdft.csv as the one before it, which read its set-up from the cache."""
    env = {**os.environ, "PILOTBDFT_CACHE_DIR": str(tmp_path / "cache"), "PILOTBDFT_NATIVE": "0",
           "PILOTBDFT_PROGRESS": "0"}
    argv = ["bdft", "--a0", "0.05", "--kp", "0", "--alpha", "1", "--freqs", "1,3", "--no-bare"]
    texts = []
    for k, clear in enumerate([False, False, True]):
        if clear:
            assert _cli("cache", "--clear", "all", env=env).returncode == 0
        r = _cli(*argv, "--out", str(tmp_path / f"out{k}"), env=env)
        assert r.returncode == 0, r.stderr
        texts.append((tmp_path / f"out{k}" / "bdft.csv").read_text())
    assert texts[0] == texts[1] == texts[2]
