"""The linearize and rpc commands end to end, and their user errors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from pilotbdft.vehicle import load_statespace


def _run(*args):
    return subprocess.run([sys.executable, "-m", "pilotbdft", *args], capture_output=True,
                          text=True, timeout=900)


def test_linearize_writes_npz_mat_and_summary(tmp_path):
    r = _run("linearize", "--a0", "0.02", "--reduce", "balanced", "--order", "6", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    sys_npz, sys_mat = load_statespace(tmp_path / "pilot.npz"), load_statespace(tmp_path / "pilot.mat")
    assert sys_npz.nstates == 6 and sys_npz.output_labels[0] == "stick_angle"
    np.testing.assert_array_equal(np.asarray(sys_npz.A), np.asarray(sys_mat.A))
    summary = json.loads((tmp_path / "linearize.json").read_text())
    red = summary["reduction"]
    assert red["method"] == "balanced" and red["error_measured"] <= red["error_bound"] * (1 + 1e-6)


def test_user_errors_are_one_line():
    for args in (["rpc", "--vehicle", "missing.toml"], ["linearize", "--kp", "0,1"],
                 ["rpc", "--a0", "2"]):
        r = _run(*args)
        assert r.returncode == 2 and r.stderr.startswith("pilotbdft: error:"), (args, r.stderr)
        assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_rpc_writes_margins(tmp_path):
    r = _run("rpc", "--kp", "0.5", "--alpha", "1", "--a0", "0.02", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "margins.json").read_text())
    s = doc["settings"][0]
    assert s["critical_gearing"] == pytest.approx(s["gain_margin"] * doc["vehicle"]["nominal_gearing"])
    header = (tmp_path / "margins.csv").read_text().splitlines()[0].split(",")
    for col in ("gain_margin", "phase_margin_deg", "critical_gearing", "critical_frequency_hz"):
        assert col in header
    for png in ("nyquist.png", "bode.png", "seat_height.png"):
        assert (tmp_path / png).stat().st_size > 10000


@pytest.mark.slow
def test_margin_map_agrees_with_the_per_setting_job(tmp_path):
    from pilotbdft.jobs.rpc import rpc_map, run_rpc
    grid = rpc_map(kps=(0.5,), alphas=(1.0, 5.0), a0="0.02", out=tmp_path)
    per = run_rpc(settings=((0.5, 5.0),), a0="0.02", seat_heights=None, plots=False)
    assert float(grid["gain_margin"].sel(kp=0.5, alpha=5.0)) == pytest.approx(float(per["gain_margin"][0]), rel=1e-9)
    assert (tmp_path / "margin_map.png").exists() and (tmp_path / "margin_map.nc").exists()
