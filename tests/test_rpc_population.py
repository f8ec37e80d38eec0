"""PAO margins over a pilot population: the verdict against Routh-Hurwitz, the statistics
against closed forms and numpy, identical pilots against the single-pilot job, and the
unstable fraction against each pilot's closed loop built independently with python-control."""
import json

import control
import numpy as np
import pytest
from matplotlib.figure import Figure

from pilotbdft.analysis.loop.distribution import (pilot_verdict, quantiles_with_inf,
                                                    unstable_fraction)
from pilotbdft.analysis.population.sampling import Spread, sample_population
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.jobs._base import Outputs
from pilotbdft.jobs.activations import Activations

from test_rpc import _analytic_case, _routh_critical

SAME = Spread(anthropometry=False, stiffness_cv=0.0, strength_cv=0.0)


def test_verdict_follows_routh_hurwitz_either_side_of_the_critical_gain():
    k_crit, _ = _routh_critical()
    below, above = pilot_verdict(_analytic_case(0.9 * k_crit)), pilot_verdict(_analytic_case(1.1 * k_crit))
    assert below["stable"] and below["max_real_pole"] < 0
    assert not above["stable"] and above["max_real_pole"] > 0
    assert below["gain_margin"] == pytest.approx(1 / 0.9, rel=1e-6)
    assert above["gain_margin"] == pytest.approx(1 / 1.1, rel=1e-6)


def test_unstable_fraction_clopper_pearson():
    # k = 0: upper bound 1 - (alpha/2)^(1/n); k = n: lower bound (alpha/2)^(1/n)
    r = unstable_fraction([True] * 20)
    assert r["fraction"] == 0 and r["ci_low"] == 0
    assert r["ci_high"] == pytest.approx(1 - 0.025 ** (1 / 20), rel=1e-9)
    r = unstable_fraction([False] * 20)
    assert r["fraction"] == 1 and r["ci_low"] == pytest.approx(0.025 ** (1 / 20), rel=1e-9)
    r = unstable_fraction([True, False, True, True])
    assert r["unstable"] == 1 and r["fraction"] == 0.25 and r["ci_low"] < 0.25 < r["ci_high"]
    assert np.isnan(unstable_fraction([])["fraction"])


def test_quantiles_rank_infinite_margins_last():
    x = np.random.default_rng(3).lognormal(size=31)
    np.testing.assert_allclose(quantiles_with_inf(x), np.quantile(x, [0.05, 0.25, 0.5, 0.75, 0.95]))
    q = quantiles_with_inf([2.0, 1.0, np.inf, np.inf, np.nan], (0.0, 0.25, 0.5, 1.0))
    assert q[0] == 1.0 and q[1] == 1.75 and np.isinf(q[2]) and np.isinf(q[3])
    assert np.all(np.isnan(quantiles_with_inf([np.nan])))


def test_identical_pilots_give_the_single_pilot_margin_with_zero_width(tmp_path):
    from pilotbdft.jobs.rpc import MarginOptions, run_rpc
    from pilotbdft.jobs.rpc_population import rpc_population
    ds = rpc_population(sample_population(2, spread=SAME), activations=Activations("0.02"), out=tmp_path)
    one = run_rpc(settings=[Setting(0.5, alpha=1.0)], activations=Activations("0.02"),
                  options=MarginOptions(seat_heights=None))
    summary = json.loads((tmp_path / "population_margins.json").read_text())
    gm = float(one["gain_margin"][0])
    q = summary["gain_margin"]["quantiles"]
    assert (ds["status"] == "ok").all() and summary["n_evaluated"] == 2
    assert max(q) - min(q) == 0 and q[0] == pytest.approx(gm, rel=1e-9)
    assert summary["critical_frequency"]["quantiles"][2] == pytest.approx(
        float(one["critical_frequency"][0]), rel=1e-9)
    assert summary["nominal"]["gain_margin"] == pytest.approx(gm, rel=1e-9)
    assert summary["unstable"]["unstable"] == (0 if bool(one["stable"][0]) else 2)
    assert summary["critical_gearing"]["quantiles"][2] == pytest.approx(float(one["critical_gearing"][0]))
    for f in ("population_margins.nc", "population_margins.csv", "population_margins.png"):
        assert (tmp_path / f).stat().st_size > 0
    assert "gearing_unit" in (tmp_path / "population_margins.csv").read_text().splitlines()[0]


def test_a_failing_pilot_is_reported_and_the_others_go_on():
    from pilotbdft.jobs.rpc_population import rpc_population
    sample = sample_population(2, spread=SAME)
    sample["mass"].values[1] = -70.0    # no such pilot: scaling refuses it
    sample["stature"].values[1] = 1.9   # (differs from the base subject, so it is scaled)
    ds = rpc_population(sample, activations=Activations("0.02"))
    assert list(ds["status"].values) == ["ok", "failed"] and ds["message"].values[1]
    summary = json.loads(ds.attrs["summary"])
    assert summary["n_evaluated"] == 1 and summary["unstable"]["n"] == 1


def test_figure_draws_into_given_axes(tmp_path):
    import xarray as xr
    from pilotbdft.plotting.population_margins import population_margins
    gm = np.array([0.8, 1.5, 2.0, np.inf])
    ds = xr.Dataset({"gain_margin": ("pilot", gm), "stable": ("pilot", gm > 1),
                     "status": ("pilot", np.array(["ok"] * 4))})
    ds.attrs["summary"] = json.dumps({"unstable": unstable_fraction(gm > 1), "nominal": {"gain_margin": 1.5},
                                      "setting": {"kp": 0.5, "alpha": 1.0}})
    fig = Figure()
    axes = fig.subplots(1, 2)
    assert population_margins(ds, axes=axes) is fig
    assert "1/4 unstable" in fig.get_suptitle()
    bars = [p.get_height() for p in axes[0].patches]
    assert sum(bars) == 3   # the infinite margin has no bin; counted in the title instead


@pytest.mark.slow
def test_unstable_fraction_equals_each_pilots_closed_loop_eigenvalues():
    """A vehicle at twice the example's gearing puts the sampled pilots on both sides of
    the boundary; each pilot's loop theta = P V theta is rebuilt here with python-control's
    positive feedback (not the job's A - B (1 + D)^-1 C) and its poles decide."""
    from pilotbdft.analysis.population.sampling import build_pilot
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.jobs.rpc_population import rpc_population
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.vehicle import Vehicle, load_vehicle
    ex = load_vehicle()
    s = ex.sys
    veh = Vehicle("example x 2", control.ss(s.A, s.B, 2 * s.C, 2 * s.D, inputs=s.input_labels,
                                            outputs=s.output_labels), ex.gearing * 2, ex.gearing_unit)
    sample = sample_population(4, seed=1)
    ds = rpc_population(sample, vehicle=veh, activations=Activations("0.02"))
    assert (ds["status"] == "ok").all()
    unstable = []
    for i in range(4):
        row = {k: sample[k].values[i].item() for k in sample.data_vars if sample[k].dims == ("pilot",)}
        pm = build_pilot_model(build_pilot(row))
        pv = pm.equations().param_vector({"kp": 0.5, "alpha": 1.0, "a0": np.full(len(pm.muscles), 0.02)})
        P = linearize_pilot(pm, pv, reduce_to="minimal", inputs=["accel_lateral", "accel_vertical"],
                            outputs=["stick_angle"])
        V = control.ss(veh.sys.A, veh.sys.B, veh.sys.C, veh.sys.D)
        loop = control.feedback(control.series(V, P), 1, sign=+1)
        unstable.append(bool(np.max(control.poles(loop).real) > 0))
    assert 0 < sum(unstable) < 4, "the test needs pilots on both sides of the boundary"
    assert list(~ds["stable"].values) == unstable
    summary = json.loads(ds.attrs["summary"])
    assert summary["unstable"]["fraction"] == sum(unstable) / 4
    assert all((g < 1) == u for g, u in zip(ds["gain_margin"].values, unstable))


@pytest.mark.slow
def test_per_pilot_activations_of_base_pilots_equal_the_shared_base_optimum(tmp_path):
    """Pilots identical to the base pilot: optimising each (eq. 59) must give the base
    pilot's own optimum, i.e. the margins of the default shared-a0 policy."""
    from pilotbdft.jobs.rpc_population import rpc_population
    sample = sample_population(2, spread=SAME)
    shared = rpc_population(sample, out=Outputs(tmp_path / "shared", plots=False))
    each = rpc_population(sample, activations=Activations("per-pilot"),
                          out=Outputs(tmp_path / "each", plots=False))
    np.testing.assert_allclose(each["gain_margin"].values, shared["gain_margin"].values, rtol=1e-6)
    assert json.loads(each.attrs["summary"])["a0_policy"].startswith("optimised per pilot")


def test_a_stored_pilot_is_not_reused_by_other_code(tmp_path, monkeypatch):
    """The per-pilot unit is keyed by the source of the code that computes it: a store
    written by other code (an older linearisation rule) is recomputed, not read back."""
    import pilotbdft.jobs.linearize as jl
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs._base import open_store
    from pilotbdft.jobs.rpc_population import _one_pilot
    from pilotbdft.pilot.params import load_pilot
    from pilotbdft.vehicle import load_vehicle
    calls, real = [], jl.pilot_statespace
    monkeypatch.setattr(jl, "pilot_statespace", lambda *a, **k: calls.append(1) or real(*a, **k))
    store, args = open_store(tmp_path), (load_pilot(), Setting(0.5, alpha=1.0), "0.02", load_vehicle())
    first = _one_pilot(*args, store, None)
    assert _one_pilot(*args, store, None) == first and len(calls) == 1   # read back
    monkeypatch.setattr("pilotbdft._code.source_hash", lambda module: "0" * 64)   # other code
    _one_pilot(*args, store, None)
    assert len(calls) == 2                                                # recomputed


def test_a0_as_a_number_is_the_same_as_its_text(tmp_path):
    """Activations(a0=0.02) (a number, as every other job takes it) gives the pilots the
    margins Activations("0.02") gives them; it used to fail every pilot."""
    from pilotbdft.jobs.rpc_population import rpc_population
    sample = sample_population(1, spread=SAME)
    ds = [rpc_population(sample, activations=Activations(a0), out=tmp_path / str(i))
          for i, a0 in enumerate((0.02, "0.02"))]
    assert [list(d["status"].values) for d in ds] == [["ok"], ["ok"]]
    assert float(ds[0]["gain_margin"][0]) == float(ds[1]["gain_margin"][0])
