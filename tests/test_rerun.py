"""A rerun of `bdft` with everything in the result store: the exports are left alone when
they are byte for byte as written from the same results, rewritten when one is missing or
altered, and neither matplotlib nor scipy.linalg is imported on the way (matplotlib costs
more than the rest of a rerun, scipy.linalg about 0.2 s of its 1.1 s). dask.array is: xarray
imports it for its first Dataset wherever dask is installed (1.2-1.8 s), and pilotbdft no
longer patches xarray to avoid that."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["bdft", "--a0", "0.05", "--freqs", "1,3", "--no-bare"]
PROBE = ("import sys, json; from pilotbdft.cli import main; rc = main({args!r}); "
         "print(json.dumps([rc] + [m in sys.modules for m in {modules!r}]))")
MODULES = ("matplotlib", "scipy.linalg")   # neither needed by a rerun


def _run(out):
    """(exit code, then whether each of MODULES was imported) of one run in a fresh
    process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", PROBE.format(args=ARGS + ["--out", str(out)], modules=MODULES)],
                          cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _stamps(out):
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.iterdir()
            if p.suffix in (".csv", ".nc", ".json", ".png")}


def test_rerun_keeps_intact_exports_and_rewrites_altered_ones(tmp_path):
    from pilotbdft.cli import main
    out = tmp_path / "o"
    assert main(ARGS + ["--out", str(out)]) == 0
    first = _stamps(out)
    assert set(first) == {"bdft.csv", "spectra.csv", "bdft.nc", "summary.json", "bdft.png",
                          "spectrogram.png"}
    assert _run(out) == [0, False, False]      # nothing to compute, nothing to write
    assert _stamps(out) == first
    (out / "bdft.png").unlink()
    summary = json.loads((out / "summary.json").read_text())
    (out / "summary.json").write_text("{}")
    assert main(ARGS + ["--out", str(out)]) == 0   # a missing and an altered file: rewritten
    again = _stamps(out)
    assert set(again) == set(first)
    rewritten = json.loads((out / "summary.json").read_text())   # by a later run: its history
    assert {**rewritten, "history": None} == {**summary, "history": None}
    assert again["bdft.csv"][1] == first["bdft.csv"][1]   # the same results, the same table


def test_rerun_after_optimised_activations_imports_no_plotting(tmp_path):
    """The default job (a0 optimised, the bare stick swept beside the optimisations, where
    the first run also builds the pilot's sweep functions and imports matplotlib): its
    rerun reads everything from the store and still imports none of MODULES."""
    from pilotbdft.cli import main
    args = ["bdft", "--freqs", "1", "--out", str(tmp_path / "o")]
    assert main(args) == 0
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", PROBE.format(args=args, modules=MODULES)], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [0, False, False]
