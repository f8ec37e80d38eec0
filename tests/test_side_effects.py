"""Importing pilotbdft changes nothing outside it: no environment variable is set and no
other library is patched (each check in a fresh process, before and after the import);
the command line sets the BLAS thread count for its own run only."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# the xarray modules whose functions pilotbdft once replaced, and the top level
_PROBE = """
import importlib, json, os, sys
import xarray
MODULES = ["xarray", "xarray.namedarray.utils", "xarray.namedarray.pycompat",
           "xarray.backends.locks", "xarray.backends.writers", "xarray.core.utils"]
def snapshot():
    out = {}
    for name in MODULES:
        mod = importlib.import_module(name)
        for attr, value in vars(mod).items():
            if callable(value) or isinstance(value, dict):
                out[f"{name}.{attr}"] = id(value)
    cache = getattr(importlib.import_module("xarray.namedarray.pycompat"),
                    "_cached_duck_array_modules", {})
    out["duck array cache"] = sorted(cache)
    return out
env, before = dict(os.environ), snapshot()
for name in sys.argv[1:]:
    importlib.import_module(name)
after = snapshot()
print(json.dumps({"env": sorted(set(os.environ.items()) ^ set(env.items())),
                  "changed": sorted(k for k in before if before[k] != after.get(k))}))
"""


def _probe(*modules):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    done = subprocess.run([sys.executable, "-c", _PROBE, *modules], cwd=ROOT, check=True,
                          env={**env, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_importing_the_package_patches_nothing_and_sets_no_environment():
    found = _probe("pilotbdft", "pilotbdft.cli", "pilotbdft.analysis", "pilotbdft.analysis.steady.sweep",
                   "pilotbdft.jobs.bdft")
    assert found == {"env": [], "changed": []}


def test_the_cli_sets_blas_threads_before_numpy_loads_and_only_for_its_run(monkeypatch):
    """A `pilotbdft` process imports numpy only after main() set OPENBLAS_NUM_THREADS=1
    (OpenBLAS reads it once); a call of main() leaves the environment as it was."""
    code = "import sys, pilotbdft.cli; print('numpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.stdout.strip() == "False"
    import pilotbdft.cli as cli
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    seen = []
    monkeypatch.setattr(cli, "_main", lambda argv: seen.append(os.environ.get("OPENBLAS_NUM_THREADS")) or 0)
    assert cli.main([]) == 0 and seen == ["1"]
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")          # the user's value wins
    assert cli.main([]) == 0 and seen[-1] == "2" and os.environ["OPENBLAS_NUM_THREADS"] == "2"


def _processes_with(marker):
    """Running processes whose environment holds `marker` (inherited by every process a
    run starts, detached or not)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and marker.encode() in (proc / "environ").read_bytes():
                state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    found.append((proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:200])
        except OSError:   # ended meanwhile, or not ours to read
            pass
    return found


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")
def test_the_main_job_on_an_empty_cache_leaves_no_process_running(tmp_path):
    """`pilotbdft bdft` with nothing compiled yet: it compiles what it needs in the
    foreground (lines on stderr for each), the large Jacobian too, and, once it has exited, nothing it started
    (compiler, cc1, Python helpers) is still running or still writing to the cache."""
    marker = f"PILOTBDFT_TEST_RUN={uuid.uuid4().hex}"
    key, value = marker.split("=")
    env = {**os.environ, "PYTHONPATH": str(ROOT), key: value,
           "PILOTBDFT_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-m", "pilotbdft", "bdft", "--a0", "0.05", "--freqs", "1",
                           "--no-bare", "--out", str(tmp_path / "out")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1800)   # a guard against hangs only
    assert done.returncode == 0, done.stderr[-2000:]
    left = _processes_with(marker)
    assert not left, left
    assert "compiling ode_" in done.stderr                # the rates: in the foreground
    assert "compiling lin_" in done.stderr                # and the Jacobian: no VM left for later
    cache = tmp_path / "cache" / "native"
    names = sorted(p.name for p in cache.iterdir())
    # no process of the run is left (above), so nothing can write there any more
    assert not [n for n in names if n.startswith("tmp") or n.endswith(".pending")], names
