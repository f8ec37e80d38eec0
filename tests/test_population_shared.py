"""Populations at sweep speed (issue 31, part 3): the pilots of a batch run through one
compiled symbolic model, and that changes no result.

The reference is an independent construction of the same pilot: its data document written
to a TOML data file, read back with `load_pilot` (the loader's own conversions), a numeric
model built from those PilotParams and swept by its own SweepRunner. The shared path
instead carries the pilot's quantities as parameter values of the one model built from the
base pilot. Both solve the same equations by harmonic balance to HB_TOL = 1e-6 (relative
residual); measured against a 1e-12 solve, that residual leaves at most 2.2e-7 of gain
error and 1.1e-5 deg of phase (`HarmonicBalanceOptions.tol`), so two such solutions may
differ by twice that: gains to rtol 1e-6, phases to 5e-5 deg.
"""
import numpy as np
import pytest

from pilotbdft.analysis.population.envelopes import PilotTask, run_pilots
from pilotbdft.analysis.population.sampling import Spread, pilot_document, sample_population
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.jobs.population import BATCH_MAX, _batches

A0 = (0.05,) * 16
SETTING = Setting(0.5, 0.0, 1.0)
FREQS = (1.3, 4.0)
GAIN_RTOL, PHASE_ATOL_DEG = 1e-6, 5e-5   # 2 x the error HB_TOL leaves (module docstring)


def _rows(sample):
    return [{k: v.values[i].item() for k, v in sample.data_vars.items() if v.dims == ("pilot",)}
            for i in range(sample.sizes["pilot"])]


def _own_model_bdft(row, tmp_path):
    """The pilot built on its own: its data file, its PilotParams, its numeric model."""
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.reader import load_pilot
    from pilotbdft.pilot.scaling import write_pilot
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    raw, _ = pilot_document(row)
    params = load_pilot(write_pilot(raw, tmp_path / "pilot.toml"))
    setting = Setting(kp=SETTING.kp * row["kp_factor"], kv=SETTING.kv,
                      alpha=SETTING.alpha * row["alpha_factor"], amplitude=SETTING.amplitude)
    runner = SweepRunner(build_pilot_model(params), SweepOptions(threads=1))
    return runner.run(setting, list(FREQS), list(A0))


def test_a_batched_pilot_through_the_shared_model_equals_its_own_model(tmp_path, monkeypatch):
    sample = sample_population(2, seed=9, spread=Spread(stiffness_cv=0.3, strength_cv=0.2,
                                                        kp_cv=0.2, alpha_cv=0.2))
    rows = _rows(sample)
    # one batch: pilot 1 runs on the model (and its compiled functions) pilot 0 used
    res = run_pilots([PilotTask(i, 0, rows[i], SETTING, FREQS, A0, threads=1) for i in range(2)])
    assert [r["status"] for r in res] == ["ok", "ok"], [r["message"] for r in res]
    assert [r["model"] for r in res] == ["shared", "shared"]   # not the per-pilot fallback
    # nothing of one pilot's point stays on the shared model (~8 MB a pilot otherwise)
    from pilotbdft.analysis.population.envelopes import shared_runner
    kept = shared_runner(None, 1).eq.__dict__.get("_memo", {})
    assert not [k for k in kept if isinstance(k, tuple) and k[0] == "point_reduction"]
    # the reference on CasADi's VM: its new numbers would otherwise compile their own
    # native code (the same operations in the same order: identical results either way)
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")
    own = _own_model_bdft(rows[1], tmp_path)
    assert own["converged"].values.all()
    np.testing.assert_allclose(res[1]["gain"], own["gain"].values, rtol=GAIN_RTOL, atol=0)
    np.testing.assert_allclose(res[1]["phase"], own["phase"].values, rtol=0, atol=PHASE_ATOL_DEG)
    # and pilot 1 is another pilot than pilot 0: the comparison can fail
    assert np.max(np.abs(res[1]["gain"] / res[0]["gain"] - 1)) > 100 * GAIN_RTOL


def _task(pilot, setting=0):
    return PilotTask(pilot, setting, None, SETTING, FREQS)


# 20 tasks (2 nominal, 9 pilots x 2 settings); default size: about four groups per worker,
# ceil(20 / (4 workers)) pilots, at most BATCH_MAX
@pytest.mark.parametrize("workers, size, longest", [(1, None, 5), (2, 3, 3), (8, None, 1),
                                                    (1, 100, 5)])
def test_batches_hold_every_task_once_in_runs_of_consecutive_pilots(workers, size, longest):
    todo = [_task(None, 0), _task(None, 1)] + [_task(p, s) for p in (0, 1, 2, 4, 5, 6, 7, 8, 40)
                                               for s in (0, 1)]
    groups = _batches(todo, workers, size)
    flat = [(t.pilot, t.setting_index) for g in groups for t in g]
    assert sorted(flat, key=str) == sorted([(t.pilot, t.setting_index) for t in todo], key=str)
    assert max(len(g) for g in groups) == longest   # (1, 100): the run 4..8 is the longest
    for g in groups:
        assert len({t.setting_index for t in g}) == 1
        if g[0].pilot is None:
            assert len(g) == 1
        else:   # consecutive pilots: one contiguous region of the store
            assert [t.pilot for t in g] == list(range(g[0].pilot, g[0].pilot + len(g)))
    assert _batches(todo * 20, 1)[-1].__len__() <= BATCH_MAX


def test_bad_batch_is_refused(tmp_path):
    from pilotbdft.jobs.population import Execution, population_job
    with pytest.raises(ValueError, match="batch must be an integer >= 1"):
        population_job(sample_population(1), [SETTING], [2.0], tmp_path, a0=list(A0),
                       execution=Execution(scheduler="inline", batch=0, progress=False))
