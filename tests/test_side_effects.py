"""Importing pilotbdft changes nothing outside it: no environment variable is set and no
other library is patched (each check in a fresh process, before and after the import);
the command line sets the BLAS thread count for its own run only."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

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
    found = _probe("pilotbdft", "pilotbdft.cli", "pilotbdft.analysis", "pilotbdft.analysis.sweep",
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
