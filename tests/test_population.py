"""Population job: failure isolation, resumable Zarr store, envelopes, Sobol indices."""
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

from pilotbdft.analysis.population.envelopes import STATUS, envelope, sensitivity, top_feedthrough
from pilotbdft.analysis.population.sampling import INPUTS, Spread, sample_population
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.jobs.population import Execution, StoreMismatch, open_population, population_job

A0 = [0.05] * 16
SETTINGS = [Setting(0.5, 0.0, 1.0)]
INLINE = Execution(scheduler="inline", progress=False)


def _small(n=2, seed=0, unreachable=None):
    s = sample_population(n, seed=seed, spread=Spread(stiffness_cv=0.3, strength_cv=0.2))
    if unreachable is not None:  # a 1.30 m pilot cannot reach the default cyclic grip
        s["stature"][unreachable] = 1.30
        s["mass"][unreachable] = 40.0
        s["sex"][unreachable] = "f"
    return s


def test_a_pilot_who_cannot_reach_is_reported_and_the_others_finish(tmp_path):
    done = []
    ds = population_job(_small(2, unreachable=0), SETTINGS, [2.0], tmp_path, a0=A0,
                        execution=INLINE, on_result=done.append)
    st = ds["status"].values[:, 0]
    assert st[0] == STATUS["unreachable"] and "cannot reach the grip" in str(ds["message"].values[0, 0])
    assert st[1] == STATUS["ok"] and np.isfinite(ds["gain"].values[1, 0, 0])
    assert np.isnan(ds["gain"].values[0, 0, 0])
    # how its orbit's conserved quantities were held is stored with it (the leaf: exact)
    assert ds["hb_pin_exact"].values[1, 0, 0] == 1 and np.isnan(ds["hb_pin_exact"].values[0, 0, 0])
    assert ds["nominal_status"].values[0] == STATUS["ok"]
    assert ds["nominal_converged"].values[0, 0] == 1 and ds["nominal_hb_pin_exact"].values[0, 0] == 1
    assert len(done) == 3  # nominal + two pilots
    env = envelope(ds)
    assert int(env["n_pilots"].sel(sex="all").values[0]) == 1
    # the rerun finds nothing to do
    again = []
    population_job(_small(2, unreachable=0), SETTINGS, [2.0], tmp_path, a0=A0,
                   execution=INLINE, on_result=again.append)
    assert again == []


def test_a_rerun_computes_only_what_is_missing(tmp_path):
    sample = _small(2, seed=4)
    population_job(sample, SETTINGS, [2.0], tmp_path, a0=A0, execution=INLINE)
    path = tmp_path / "population.zarr"
    before = open_population(path).load()
    for name in sample.data_vars:  # the sample is stored as drawn
        np.testing.assert_array_equal(before[name].values, sample[name].values)
    # forget pilot 1 (as if killed before its status was written)
    xr.Dataset({"status": (("pilot", "setting"), np.zeros((1, 1), "i1"))}).to_zarr(
        path, region={"pilot": slice(1, 2), "setting": slice(0, 1)}, consolidated=False)
    redone = []
    after = population_job(sample, SETTINGS, [2.0], tmp_path, a0=A0, execution=INLINE,
                           on_result=redone.append).load()
    assert [(r["pilot"], r["setting"]) for r in redone] == [(1, 0)]
    xr.testing.assert_identical(before.drop_vars("seconds"), after.drop_vars("seconds"))
    with pytest.raises(StoreMismatch, match="other inputs"):
        population_job(sample, SETTINGS, [2.5], tmp_path, a0=A0, execution=INLINE)


@pytest.mark.parametrize("kw, msg", [(dict(execution=Execution(workers=0)), "workers must be an integer >= 1"),
                                     (dict(a0=[0.1] * 3), "a0 needs 16 activations")])
def test_bad_job_options_are_refused(tmp_path, kw, msg):
    with pytest.raises(ValueError, match=msg):
        population_job(_small(1), SETTINGS, [2.0], tmp_path, **{"a0": A0, "execution": INLINE, **kw})


def _synthetic(n=64, seed=0):
    """A population whose peak gain is a known linear function of the latent uniforms."""
    s = sample_population(n, seed=seed, spread=Spread(kp_cv=0.1))
    u = s["u"].values
    peak = 1.0 + 3.0 * u[:, INPUTS.index("stature")] + 1.0 * u[:, INPUTS.index("strength")]
    f = np.array([1.0, 2.0, 4.0])
    shape = np.array([0.5, 1.0, 0.25])
    ds = s.assign(gain=(("pilot", "setting", "frequency"), peak[:, None, None] * shape[None, None, :]),
                  phase=(("pilot", "setting", "frequency"), np.zeros((n, 1, 3))),
                  status=(("pilot", "setting"), np.full((n, 1), STATUS["ok"], "i1")))
    return ds.assign_coords(frequency=f, setting=[0])


def test_envelope_quantiles_are_the_pilots_quantiles_per_sex():
    ds = _synthetic()
    env = envelope(ds)
    g = ds["gain"].values[:, 0, :]
    for sex, sel in (("all", slice(None)), ("f", ds["sex"].values == "f"), ("m", ds["sex"].values == "m")):
        np.testing.assert_allclose(env["gain"].sel(sex=sex, quantile=0.5).values[0], np.median(g[sel], 0))
        np.testing.assert_allclose(env["peak_gain"].sel(sex=sex, quantile=0.95).values[0],
                                   np.quantile(g[sel].max(1), 0.95))
    assert (env["resonance_hz"].values == 2.0).all()


def test_sobol_indices_of_a_linear_model_match_the_analytic_values():
    """y = 3 u_stature + u_strength (independent uniforms): S_stature = 9/10, S_strength =
    1/10, all others 0; RBD-FAST from 512 LHS pilots within 0.06 (its bias at M = 6 and
    this size is a few hundredths)."""
    S = sensitivity(_synthetic(512, seed=1))
    s1 = S["S1"].sel(output="peak_gain", setting=0)
    assert s1.sel(input="stature") == pytest.approx(0.9, abs=0.06)
    assert s1.sel(input="strength") == pytest.approx(0.1, abs=0.06)
    others = [i for i in S["input"].values if i not in ("stature", "strength")]
    assert np.all(np.abs(s1.sel(input=others).values) < 0.06)
    assert "kp" in S["input"].values and "alpha" not in S["input"].values  # alpha does not vary
    top, rho = top_feedthrough(_synthetic(64), k=3)
    assert list(top["peak_gain"]) == sorted(top["peak_gain"], reverse=True)
    # stature (mixed with sex) ranks first, strength (monotone in its latent) second
    assert list(rho.abs().sort_values(ascending=False).index[:2]) == ["stature", "strength_factor"]


_CHILD = textwrap.dedent("""
    import sys
    from pilotbdft.analysis.population.sampling import Spread, sample_population
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.population import Execution, population_job
    if __name__ == "__main__":
        s = sample_population(3, seed=5, spread=Spread(stiffness_cv=0.3, strength_cv=0.2))
        population_job(s, [Setting(0.5, 0.0, 1.0)], [1.5, 3.0], sys.argv[1], a0=[0.05] * 16,
                       execution=Execution(scheduler="inline", progress=False))
""")


def _finished(store) -> int:
    """Tasks finished in a store another process is writing (0 while it cannot be read)."""
    try:
        ds = open_population(store)
        return int((ds["status"].values != 0).sum() + (ds["nominal_status"].values != 0).sum())
    except Exception:
        return 0


@pytest.mark.slow
def test_killed_run_resumed_equals_an_uninterrupted_run(tmp_path):
    """Every run in a fresh process with the same environment: the uninterrupted one, the
    killed one and its resumption. (OpenBLAS with 1 and 2 threads gives results that
    differ at ~1e-13, and the command line's main() sets OPENBLAS_NUM_THREADS=1 for its
    run and the processes it starts, while this process's OpenBLAS started with its
    default: a reference computed here did not match what a child stored.)"""
    sample = sample_population(3, seed=5, spread=Spread(stiffness_cv=0.3, strength_cv=0.2))
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    env = {**os.environ, "PYTHONPATH": os.getcwd()}

    def job(folder):
        return [sys.executable, str(script), str(tmp_path / folder)]
    t0 = time.perf_counter()
    subprocess.run(job("full"), env=env, check=True)
    took = time.perf_counter() - t0
    proc = subprocess.Popen(job("cut"), env=env)
    store = tmp_path / "cut" / "population.zarr"
    total = sample.sizes["pilot"] + 1  # and the nominal pilot
    rng = random.Random(29)            # seeded: the same kill point on every run
    target = rng.randrange(total)  # kill during task number target + 1
    guard = time.time() + 1800         # only turns a hang into a failure
    while _finished(store) < target and proc.poll() is None:   # the event: tasks done
        assert time.time() < guard, "the child made no progress"
        time.sleep(0.05)
    time.sleep(rng.uniform(0.0, 0.5) * took / total)   # a point inside the next task
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _finished(store) < total  # it really was interrupted (or had not begun)
    subprocess.run(job("cut"), env=env, check=True)   # resumed
    full = open_population(tmp_path / "full" / "population.zarr").load()
    resumed = open_population(store).load()
    assert (resumed["status"].values != 0).all() and (resumed["nominal_status"].values != 0).all()
    for ds in (full, resumed):   # when each store was created: seconds apart by design
        ds.attrs.pop("history")
    xr.testing.assert_identical(full.drop_vars("seconds"), resumed.drop_vars("seconds"))


@pytest.mark.slow
def test_local_cluster_gives_the_inline_results(tmp_path):
    sample = _small(2, seed=6)
    a = population_job(sample, SETTINGS, [2.0], tmp_path / "a", a0=A0, execution=INLINE).load()
    b = population_job(sample, SETTINGS, [2.0], tmp_path / "b", a0=A0,
                       execution=Execution(workers=1, progress=False, batch=2)).load()   # one Dask task
    xr.testing.assert_allclose(a.drop_vars(["seconds", "message"]), b.drop_vars(["seconds", "message"]),
                               rtol=1e-9)


def test_shared_symbolic_model_gives_the_per_pilot_model_bdft():
    """A scaled pilot through the one compiled symbolic model (its quantities as parameter
    values) and through its own numeric model: the same equations (test_sensitivity shows
    1e-12), so the gains differ only by integration error (CVODES rtol 1e-6 on the scaled
    response); 1e-4 relative also allows one more or fewer cycles before steady state."""
    from pilotbdft.analysis.population.envelopes import PilotTask, run_pilot
    row = {k: v.values[1].item() for k, v in _small(2, seed=9).data_vars.items() if v.dims == ("pilot",)}
    res = {shared: run_pilot(PilotTask(1, 0, row, SETTINGS[0], (2.5,), tuple(A0), shared_model=shared))
           for shared in (True, False)}
    assert res[True]["status"] == res[False]["status"] == "ok"
    np.testing.assert_allclose(res[True]["gain"], res[False]["gain"], rtol=1e-4)
    np.testing.assert_allclose(res[True]["phase"], res[False]["phase"], atol=1e-2)
