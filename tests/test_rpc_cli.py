"""The linearize and rpc commands end to end, and their user errors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.jobs._base import Outputs
from pilotbdft.jobs.activations import Activations
from pilotbdft.jobs.rpc import MarginOptions
from pilotbdft.vehicle import load_statespace


GUARD_S = 1800   # the run ends by exiting; this guard only turns a hang into a failure


def _run(*args):
    return subprocess.run([sys.executable, "-m", "pilotbdft", *args], capture_output=True,
                          text=True, timeout=GUARD_S)


def test_linearize_writes_npz_mat_and_summary(tmp_path):
    order = 6   # balanced truncation keeps the order asked for
    r = _run("linearize", "--a0", "0.02", "--reduce", "balanced", "--order", str(order), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    sys_npz, sys_mat = load_statespace(tmp_path / "pilot.npz"), load_statespace(tmp_path / "pilot.mat")
    assert sys_npz.nstates == order and sys_npz.output_labels[0] == "stick_angle"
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
    """`rpc` writes margins.json/csv and the figures; the written gain margin is checked
    against the closed-loop poles of a loop rebuilt here, not only against itself."""
    r = _run("rpc", "--kp", "0.5", "--alpha", "1", "--a0", "0.02", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "margins.json").read_text())
    s = doc["settings"][0]
    assert s["critical_gearing"] == pytest.approx(s["gain_margin"] * doc["vehicle"]["nominal_gearing"])
    header = (tmp_path / "margins.csv").read_text().splitlines()[0].split(",")
    for col in ("gain_margin", "delay_margin_s", "critical_gearing", "critical_frequency_hz"):
        assert col in header
    for png in ("nyquist.png", "bode.png", "seat_height.png"):
        assert (tmp_path / png).stat().st_size > 10000
    # independent of the job: the loop rebuilt here from the linearised pilot (same
    # setting) and the example vehicle has closed-loop poles that cross the imaginary
    # axis between 1 - 1e-5 and 1 + 1e-5 times the written gain margin
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.analysis.loop.margins import closed_loop_poles, loop_transfer
    from pilotbdft.analysis.operating import reflex_params
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.vehicle import load_vehicle
    pm = build_pilot_model()
    pv = reflex_params(pm, pm.equations().param_vector({"kp": 0.5, "alpha": 1.0,
                                                        "a0": np.full(len(pm.muscles), 0.02)}))
    P = linearize_pilot(pm, pv, reduce_to="minimal", inputs=["accel_lateral", "accel_vertical"],
                        outputs=["stick_angle"])
    L = loop_transfer(P, load_vehicle().sys)
    k = s["gain_margin"]
    lo, hi = closed_loop_poles(L, k * (1 - 1e-5)), closed_loop_poles(L, k * (1 + 1e-5))
    assert np.sign(lo.real.max()) != np.sign(hi.real.max()), (lo.real.max(), hi.real.max())


@pytest.mark.slow
def test_margin_map_agrees_with_the_per_setting_job(tmp_path):
    from pilotbdft.jobs.rpc import rpc_map, run_rpc
    grid = rpc_map(kps=(0.5,), alphas=(1.0, 5.0), activations=Activations("0.02"), out=tmp_path)
    per = run_rpc(settings=[Setting(0.5, alpha=5.0)], activations=Activations("0.02"),
                  options=MarginOptions(seat_heights=None))
    assert float(grid["gain_margin"].sel(kp=0.5, alpha=5.0)) == pytest.approx(float(per["gain_margin"][0]), rel=1e-9)
    assert (tmp_path / "margin_map.png").exists() and (tmp_path / "margin_map.nc").exists()


@pytest.mark.parametrize("args", [["--amplitudes", "1"], ["--population", "0"], ["--seed", "1"], ["--stiffness-cv", "0.1"],
                                  ["--population", "2", "--strength-cv", "-1"],
                                  ["--describing", "--kp", "0,1"], ["--describing", "--amplitudes", "0,1"],
                                  ["--describing", "--gearing", "-1"], ["--population", "2", "--alpha", "1,5"],
                                  ["--map", "--kp", "x"], ["--closed-loop"],
                                  ["--describing", "--from-rest", "10"],
                                  ["--describing", "--closed-loop", "--from-rest", "-1"],
                                  ["--amplitude", "2", "--describing"], ["--amplitude", "-1"],
                                  ["--amplitude", "2", "--gearing", "2"]])
def test_rpc_mode_errors_are_one_line_before_any_work(args, capsys, tmp_path):
    from pilotbdft.cli import main
    assert main(["rpc", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pilotbdft: error:"), err
    assert not list(tmp_path.glob("*.nc"))


def test_rpc_map_from_the_cli_equals_the_per_setting_job(tmp_path, capsys):
    import xarray as xr
    from pilotbdft.cli import main
    from pilotbdft.jobs.rpc import run_rpc
    assert main(["rpc", "--map", "--kp", "0.5", "--alpha", "1", "--a0", "0.02", "--out", str(tmp_path)]) == 0
    assert "kp 0.5:" in capsys.readouterr().out
    with xr.open_dataset(tmp_path / "margin_map.nc") as grid:
        gm = float(grid["gain_margin"].sel(kp=0.5, alpha=1.0))
    one = run_rpc(settings=[Setting(0.5, alpha=1.0)], activations=Activations("0.02"),
                  options=MarginOptions(seat_heights=None))
    assert gm == pytest.approx(float(one["gain_margin"][0]), rel=1e-9)
    assert (tmp_path / "margin_map.png").stat().st_size > 10000


def test_rpc_describing_small_amplitude_gives_the_linear_margin(tmp_path, capsys):
    """At 0.05 m/s^2 the nonlinear sweeps' harmonic balance is the linear boundary (the
    describing function tends to the linear BDFT), read back from limit_cycles.json."""
    from pilotbdft.cli import main
    assert main(["rpc", "--describing", "--a0", "0.02", "--amplitudes", "0.05", "--freqs", "1.35,1.5,1.65",
                 "--out", str(tmp_path)]) == 0
    assert "balance at gearing" in capsys.readouterr().out
    doc = json.loads((tmp_path / "limit_cycles.json").read_text())
    (b,), lin = doc["balance"], doc["linear"]
    assert b["gearing_factor"] == pytest.approx(lin["gain_margin"], rel=2e-3)
    assert b["frequency_hz"] == pytest.approx(lin["critical_frequency_hz"], rel=2e-3)
    assert [g["gearing_factor"] for g in doc["gearings"]] == pytest.approx(
        [1.0, 1.1 * lin["gain_margin"], 1.3 * lin["gain_margin"]])
    import xarray as xr
    from matplotlib.figure import Figure
    from pilotbdft.plotting.describing import balance_gearing
    assert (tmp_path / "describing.png").stat().st_size > 10000
    ax = Figure().subplots()
    with xr.open_dataset(tmp_path / "describing.nc") as df:
        assert balance_gearing(df, ax=ax) is ax.figure
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert dashed and dashed[0].get_ydata()[0] == pytest.approx(lin["gain_margin"])


def test_rpc_population_from_the_cli(tmp_path, capsys):
    """The summary's fraction and median are those of the per-pilot table it wrote."""
    import pandas as pd
    from pilotbdft.cli import main
    assert main(["rpc", "--population", "2", "--seed", "2", "--a0", "0.02", "--out", str(tmp_path)]) == 0
    assert "unstable at the nominal gearing" in capsys.readouterr().out
    doc = json.loads((tmp_path / "population_margins.json").read_text())
    table = pd.read_csv(tmp_path / "population_margins.csv")
    ok = table[table["status"] == "ok"]
    assert doc["n_evaluated"] == len(ok) == 2
    assert doc["unstable"]["unstable"] == int((~ok["stable"].astype(bool)).sum())
    assert doc["gain_margin"]["quantiles"][2] == pytest.approx(float(np.median(ok["gain_margin"])))
    assert (tmp_path / "population_margins.png").stat().st_size > 10000


def test_rpc_population_spread_options_reach_the_sample(tmp_path, capsys):
    """No scatter at all: every pilot is the base pilot, so the distribution has zero width."""
    from pilotbdft.cli import main
    assert main(["rpc", "--population", "2", "--no-anthropometry", "--stiffness-cv", "0", "--strength-cv", "0",
                 "--a0", "0.02", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "population_margins.json").read_text())
    q = doc["gain_margin"]["quantiles"]
    assert max(q) == min(q) == pytest.approx(doc["nominal"]["gain_margin"], rel=1e-12)


def test_margins_flag_muscles_on_the_reflex_kink(tmp_path):
    """a0 = 0 with kp > 0: every muscle sits on the lower clip at the operating point; the
    margins say so (dataset, CSV, JSON), with the rule that decides them."""
    import csv
    import json
    from pilotbdft.jobs.rpc import run_rpc
    ds = run_rpc(settings=[Setting(0.5, alpha=1.0), Setting(0.0, alpha=1.0)],
                 activations=Activations("0"), options=MarginOptions(seat_heights=None, check=False),
                 out=Outputs(tmp_path, plots=False))
    assert list(ds["muscles_on_kink"].values) == [16, 0]          # kp = 0: no reflex, no kink
    rows = list(csv.DictReader((tmp_path / "margins.csv").open()))
    assert [int(r["muscles_on_kink"]) for r in rows] == [16, 0]
    info = json.loads((tmp_path / "margins.json").read_text())["settings"]
    on_kink = [s["linear_pilot"]["muscles_on_kink"] for s in info]
    assert len(on_kink[0]) == 16 and on_kink[1] == []
