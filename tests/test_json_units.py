"""Every number in the JSON of bdft (summary.json), claims (claims.json,
claims_numbers.json), fit --design (design.json), tasks (tasks.json), linearize
(linearize.json), rpc (margins.json, limit_cycles.json, population_margins.json) and
optimize (a0_*.json) has its unit, by
its key's ending (`io.units.key_unit`) or in a ``units`` map of an enclosing object; every
such unit parses in UDUNITS (cf-units, an independent parser) and is in `io.units.UNITS`;
per-muscle vectors are keyed by muscle label; each file is a JSON object carrying the
run's ``history`` and inputs hash (issue 29)."""
from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

cf_units = pytest.importorskip("cf_units", reason="cf-units comes with compliance-checker")

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "docs" / "runs"
SKIP = {"units", "history", "inputs_sha256"}


def _raise(name):
    raise ValueError(f"not strict JSON: {name}")


def _load(path):
    return json.loads(Path(path).read_text(), parse_constant=_raise)


def unitless(obj, scope=None, keys=(), found=None):
    """(paths of the numbers without a unit, units found): a number's unit is that of the
    innermost key on its path that an enclosing ``units`` map lists or whose ending
    names one (so a vector keyed by muscle takes the unit of the key holding it)."""
    from pilotbdft.io.units import key_unit
    found = ([], []) if found is None else found
    scope = scope or {}
    if isinstance(obj, dict):
        if isinstance(obj.get("units"), dict):
            scope = {**scope, **{k: v for k, v in obj["units"].items() if isinstance(v, str)}}
            found[1].extend(obj["units"].values())
        for k, v in obj.items():
            if k not in SKIP:
                unitless(v, scope, keys + (k,), found)
    elif isinstance(obj, list):
        for v in obj:
            unitless(v, scope, keys, found)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        for k in reversed(keys):
            unit = scope.get(k) or key_unit(k)
            if unit:
                found[1].append(unit)
                break
        else:
            found[0].append(".".join(keys))
    return found


def _unnamed_vectors(obj, where="", n=16):
    """Paths of lists of `n` numbers (one per muscle) not keyed by muscle."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _unnamed_vectors(v, f"{where}.{k}", n)
    elif isinstance(obj, list):
        if len(obj) == n and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obj):
            out.append(where)
        for v in obj:
            out += _unnamed_vectors(v, where, n)
    return out


def _absolute_paths(obj, where=""):
    """Paths of strings that hold an absolute path (a word "/folder/..." or the home or
    working folder of this machine)."""
    import os
    import re
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _absolute_paths(v, f"{where}.{k}")]
    if isinstance(obj, list):
        return [p for v in obj for p in _absolute_paths(v, where)]
    if isinstance(obj, str) and (re.search(r"(^|[\s'\"(=])/[\w.-]+/", obj)
                                 or str(Path.home()) in obj or os.getcwd() in obj):
        return [where]
    return []


def check_document(doc, labels, job=None):
    """The checks of this module on one document."""
    from pilotbdft.io.units import UNITS
    missing, units = unitless(doc)
    assert missing == [], sorted(set(missing))
    assert units, "no unit at all"
    assert sorted({u for u in units if u not in UNITS}) == []
    for u in set(units):
        cf_units.Unit(u)   # raises on a unit UDUNITS cannot parse
    assert _unnamed_vectors(doc) == []
    assert _absolute_paths(doc) == []
    assert isinstance(doc, dict) and "pilotbdft" in doc["history"]
    assert len(doc["inputs_sha256"]) == 64
    if job is not None:
        assert f"pilotbdft.jobs.{job} " in doc["history"], doc["history"]


def _labels():
    from pilotbdft.pilot.params import load_pilot
    return [m.label for m in load_pilot().enabled_muscles]


def test_the_checker_finds_a_number_without_unit():
    """The walk itself: a unit by key ending, by a map, inherited by a muscle-keyed vector;
    a bare number and an unnamed vector are found."""
    doc = {"peak_hz": 1.0, "units": {"a0": "1"}, "a0": {"BIC": 0.1}, "x": {"cost": 2.0},
           "v": list(range(16)), "rule": "|dJ/dz| <= 1e-3, kp/10", "file": "in /tmp/x/a.toml"}
    missing, units = unitless(doc)
    assert missing == ["x.cost"] + ["v"] * 16 and sorted(set(units)) == ["1", "Hz"]
    assert _unnamed_vectors(doc) == [".v"]
    assert _absolute_paths(doc) == [".file"]


def test_summary_json_is_an_object_with_history_units_and_named_a0(tmp_path):
    """One pilot setting at one frequency, a0 fixed: summary.json is an object whose
    settings hold the trend numbers, units for every number, a0 by muscle; its largest
    swept gain is the gain bdft.nc holds (a second file)."""
    import xarray as xr
    from pilotbdft.jobs._base import PILOT_SETTINGS, Outputs
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.bdft import run_bdft
    args = ([2.0], PILOT_SETTINGS[:1])
    run_bdft(Outputs(tmp_path, plots=False), *args, activations=Activations(a0=0.05))
    doc = _load(tmp_path / "summary.json")
    check_document(doc, _labels(), "run_bdft")
    assert doc["inputs_sha256"] == run_bdft.inputs_hash(tmp_path, *args,
                                                        activations=Activations(a0=0.05))
    (row,) = doc["settings"]
    assert row["a0"] == dict.fromkeys(_labels(), 0.05) and row["J"] is None
    with xr.open_dataset(tmp_path / "bdft.nc", engine="h5netcdf") as ds:
        assert row["max_swept_gain"] == float(ds["gain"].max())
        assert ds.attrs["inputs_sha256"] == doc["inputs_sha256"]


def _tables():
    spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "docs" / "tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_claims_files_from_the_recorded_numbers(tmp_path):
    """write_claims fed the recorded claims run's entries and numbers (the format before
    issue 29: a list, a0 as a list beside its labels): both files are objects with units
    for every number (J's by each reading's cost scaling) and a0 by muscle, and
    docs/tables.py renders every table from them exactly as from the recorded files."""
    from pilotbdft.analysis import claims as C
    from pilotbdft.io.provenance import recorded
    from pilotbdft.io.units import COST_UNITS
    from pilotbdft.jobs.claims import write_claims
    old = RUNS / "claims"
    entries = _load(old / "claims.json")
    nums = _load(old / "claims_numbers.json")
    scaling = {r.name: r.cost_scaling for r in C.READINGS}
    readings = {name: {**n, "cost_scaling": scaling[name]} for name, n in nums["readings"].items()}
    assert "normalised" in scaling.values() and set(readings) <= set(scaling)
    runs = tmp_path / "runs"
    for d in RUNS.iterdir():
        if d.is_dir():
            shutil.copytree(d, runs / d.name)
    recorded("write_claims")(write_claims)(runs / "claims", entries, readings,
                                           nums["linear_check"])
    new_entries, new_nums = _load(runs / "claims" / "claims.json"), _load(runs / "claims" / "claims_numbers.json")
    for doc in (new_entries, new_nums):
        check_document(doc, _labels(), "write_claims")
    assert new_entries["entries"] == entries
    for name, n in new_nums["readings"].items():
        assert n["units"]["J"] == COST_UNITS[scaling[name]]
        for key, s in n["settings"].items():
            old_s = nums["readings"][name]["settings"][key]
            assert s["a0"] == dict(zip(old_s["labels"], old_s["a0"]))
    T = _tables()
    for table, render in T.TABLES.items():
        was, now = T.Runs(RUNS), T.Runs(runs)
        assert render(now) == render(was), table


def test_design_json(tmp_path):
    """fit --design: frequencies, half-widths, noise and Fisher information with units."""
    from pilotbdft.jobs.fit import run_design
    d = run_design(tmp_path, 3)
    doc = _load(tmp_path / "design.json")
    check_document(doc, _labels(), "run_design")
    assert doc["a0"] == dict.fromkeys(_labels(), d["a0"]["BIC"])
    info = np.array(doc["fisher_information"])
    assert info.shape == (len(doc["candidates_hz"]), 2, 2)
    np.testing.assert_allclose(info, info.transpose(0, 2, 1))   # symmetric, as Fisher is


def test_tasks_json(tmp_path):
    """tasks (a small search): every number with a unit, a0 by muscle; the variances the
    file holds per task are those of the netCDF file beside it."""
    import xarray as xr
    from pilotbdft.analysis.tasks.optimize import TaskOptions
    from pilotbdft.jobs.tasks import TasksOptions, run_tasks
    o = TasksOptions(search=TaskOptions(c_grid=(0.005,), maxiter=3), weight_factors=(),
                     freqs_hz=(0.5, 5.0, 9), check=False)
    run_tasks(tmp_path, o)
    doc = _load(tmp_path / "tasks.json")
    check_document(doc, _labels(), "run_tasks")
    for task, rec in doc["tasks"].items():
        assert sorted(rec["parameters"]["a0"]) == sorted(_labels()), task
    with xr.open_dataset(tmp_path / "tasks.nc", engine="h5netcdf") as ds:
        names = [str(n) for n in ds["task_name"].values]
        for key, var in (("stick_angle_variance_rad2", "stick_angle_variance"),
                         ("grip_force_variance_N2", "grip_force_variance")):
            assert [doc["tasks"][t][key] for t in names] == ds[var].values.tolist()
            assert cf_units.Unit(ds[var].attrs["units"]) == cf_units.Unit(doc["units"][key])


def test_fit_json(tmp_path):
    """fit (linear forward model, exact data from the linear pilot at kp = 0.5, alpha = 2):
    every number with a unit, a0 by muscle, and the estimate back at the truth."""
    from pilotbdft.analysis.identification.fit import LinearBDFT
    from pilotbdft.analysis.identification.measured import Measured
    from pilotbdft.jobs.fit import run_fit
    from pilotbdft.pilot.assembly import build_pilot_model
    f = np.array([0.8, 2.0, 4.0, 6.0])
    G, _ = LinearBDFT(build_pilot_model(), np.full(16, 0.05))(0.5, 2.0, f)
    meas = Measured(f, np.abs(G), np.degrees(np.angle(G)), np.array(["PT"] * f.size))
    run_fit(meas, tmp_path, a0=0.05, forward="linear", a0_check=False)
    doc = _load(tmp_path / "fit.json")
    check_document(doc, _labels(), "run_fit")
    assert doc["PT"]["a0"] == dict.fromkeys(_labels(), 0.05)
    assert doc["PT"]["kp"] == pytest.approx(0.5, abs=1e-6)
    assert doc["PT"]["alpha"] == pytest.approx(2.0, rel=1e-6)


def test_linear_bdft_summary_json(tmp_path):
    """bdft --linear: the linear pilot's summary and its harmonic-balance check, with units."""
    from pilotbdft.jobs._base import PILOT_SETTINGS
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.linear_bdft import run_linear_bdft
    run_linear_bdft(tmp_path, [1.0, 2.0], PILOT_SETTINGS[:1], activations=Activations(a0=0.05))
    doc = _load(tmp_path / "summary.json")
    check_document(doc, _labels(), "run_linear_bdft")
    (row,) = doc["settings"].values()
    assert sorted(row["linear_pilot"]["clip_slopes"]) == sorted(_labels())
    assert len(row["check"]["gain_linear"]) == len(row["check"]["frequencies_hz"])


def test_tasks_units_cover_the_recorded_population_run():
    """The population part of tasks.json (too slow to run here): every number of the
    recorded `tasks --population 8` run has a unit under `TASKS_UNITS` and key endings."""
    from pilotbdft.io.files import muscle_keyed
    from pilotbdft.jobs.tasks import TASKS_UNITS
    doc = _load(RUNS / "tasks_population" / "tasks.json")
    assert doc["population"]["pilots"] == 8
    doc["setup"].pop("units", None)   # the free-text map of the format before issue 29
    from pilotbdft.io.units import UNITS
    missing, units = unitless(muscle_keyed({**doc, "units": TASKS_UNITS}, _labels()))
    assert missing == [] and set(units) <= set(UNITS)
    for u in set(units):
        cf_units.Unit(u)


def test_linearize_json(tmp_path):
    """linearize on the kink (three muscles active, kp = 1.25: most clips on their lower
    bound), minimal, with the check: every number with a unit, a0 by muscle; the modes the
    file lists are those of the A matrix pilot.npz holds (a second file, eigenvalues)."""
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.linearize import StateSpaceOptions, run_linearize
    a0 = dict.fromkeys(_labels(), 0.0) | {"PECM1": 0.048, "FCU": 0.052, "PT": 0.033}
    run_linearize(setting=Setting(1.25, alpha=1.0), activations=Activations(a0=list(a0.values())),
                  options=StateSpaceOptions("minimal"), out=tmp_path)
    doc = _load(tmp_path / "linearize.json")
    check_document(doc, _labels(), "run_linearize")
    assert doc["linear_pilot"]["kink_slopes"] and doc["a0"] == a0
    lam = np.linalg.eigvals(np.load(tmp_path / "pilot.npz")["A"])
    wn_hz = np.abs(lam[lam.imag > 0]) / (2 * np.pi)
    np.testing.assert_allclose([m["frequency_hz"] for m in doc["modes"]],
                               sorted(wn_hz[wn_hz > 1e-3]), rtol=1e-9)


def test_margins_json(tmp_path):
    """rpc, one setting at fixed a0, with the linear check: every number with a unit
    (gearings in the vehicle's gearing unit), and the vehicle's parameters carry the units
    of its data file (read here with tomllib, a second reader)."""
    import tomllib
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs._base import Outputs
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.rpc import MarginOptions, run_rpc
    from pilotbdft.io.units import udunits
    from pilotbdft.vehicle.model import load_vehicle
    run_rpc(settings=[Setting(0.5, alpha=1.0)], activations=Activations(a0=0.05),
            options=MarginOptions(freqs=(1.0, 2.0), seat_heights=None),
            out=Outputs(tmp_path, plots=False))
    doc = _load(tmp_path / "margins.json")
    check_document(doc, _labels(), "run_rpc")
    data = tomllib.loads(Path(load_vehicle().source).read_text())["parameters"]
    veh = doc["vehicle"]
    assert set(veh["units"]) == set(veh["parameters"]) > set(data)
    for name, entry in data.items():
        assert veh["parameters"][name] == entry["value"]
        assert veh["units"][name] == udunits(entry["unit"]), name
    assert doc["units"]["critical_gearing"] == udunits(veh["gearing_unit"])
    (s,) = doc["settings"]
    assert s["least_damped_pole"]["real_per_s"] == s["growth_rate_per_s"]
    assert s["check"]["verdict"] == "agrees"


def test_limit_cycles_json(tmp_path):
    """rpc --describing at one small amplitude: every number with a unit; at 0.05 m/s^2 the
    balance gearing is the linear gain margin (the describing function tends to the linear
    pilot), and the gearings are their factors times the nominal gearing."""
    from pilotbdft.jobs._base import Outputs
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.rpc_describing import DescribingOptions, rpc_describing
    rpc_describing(activations=Activations(a0=0.02), out=Outputs(tmp_path, plots=False),
                   options=DescribingOptions(amplitudes=(0.05,), freqs=(1.35, 1.5, 1.65)))
    doc = _load(tmp_path / "limit_cycles.json")
    check_document(doc, _labels(), "rpc_describing")
    (b,) = doc["balance"]
    assert b["gearing_factor"] == pytest.approx(doc["linear"]["gain_margin"], rel=2e-3)
    for g in doc["gearings"]:
        assert g["gearing"] == pytest.approx(g["gearing_factor"] * doc["nominal_gearing"])


def test_limit_cycles_units_cover_the_recorded_closed_loop_run():
    """The closed-loop part of limit_cycles.json (too slow to run here): every number of
    the recorded `rpc --describing --closed-loop` run has a unit under the map the job
    writes now."""
    from pilotbdft.io.units import UNITS
    from pilotbdft.jobs.rpc_describing import _units
    doc = _load(RUNS / "rpc_closed_loop" / "limit_cycles.json")
    assert any(g.get("closed_loop") for g in doc["gearings"])
    missing, units = unitless({**doc, "units": _units(doc["gearing_unit"])})
    assert missing == [] and set(units) <= set(UNITS)
    for u in set(units):
        cf_units.Unit(u)


def test_population_margins_json(tmp_path):
    """rpc --population, two sampled pilots at fixed a0: every number with a unit (each
    margin's quantiles in that margin's unit, not the probabilities'), a0 by muscle; the
    quantiles of the gain margin are those of the per-pilot netCDF file beside it
    (numpy's quantile, a second computation)."""
    import xarray as xr
    from pilotbdft.analysis.population.sampling import sample_population
    from pilotbdft.jobs._base import Outputs
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.rpc_population import rpc_population
    rpc_population(sample_population(2, seed=0), activations=Activations("0.02"),
                   out=Outputs(tmp_path, plots=False))
    doc = _load(tmp_path / "population_margins.json")
    check_document(doc, _labels(), "rpc_population")
    assert doc["status_counts"] == {"ok": 2} and doc["nominal"]["a0"] == dict.fromkeys(_labels(), 0.02)
    assert doc["units"]["quantiles"] == "1" and doc["critical_frequency"]["units"]["quantiles"] == "Hz"
    with xr.open_dataset(tmp_path / "population_margins.nc", engine="h5netcdf") as ds:
        gm = ds["gain_margin"].values[ds["status"].values == "ok"]
        np.testing.assert_allclose(doc["gain_margin"]["quantiles"], np.quantile(gm, doc["quantiles"]))


def test_optimize_json(tmp_path, capsys):
    """pilotbdft optimize on a short horizon: every number with a unit (J in the cost
    scaling's), a0 and the operating point by muscle, the optimiser's evaluations under a
    key of their own (``history`` is the run's provenance line); J is the sum of its two
    terms, and the CSV beside it holds the same a0."""
    import csv
    from pilotbdft.cli import main
    from pilotbdft.io.units import COST_UNITS
    assert main(["optimize", "--kp", "0", "--duration", "0.5", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    doc = _load(tmp_path / "a0_kp0_alpha1_gradient.json")
    check_document(doc, _labels())
    assert "pilotbdft optimize --kp 0" in doc["history"] and isinstance(doc["J_per_evaluation"], list)
    assert doc["units"]["J"] == COST_UNITS[doc["settings"]["cost_scaling"]]
    b = doc["breakdown"]
    assert b["J"] == pytest.approx(b["J_posture"] + b["J_work"], rel=1e-12)
    rows = list(csv.DictReader((tmp_path / "a0_kp0_alpha1_gradient.csv").open()))
    assert {r["muscle"]: float(r["a0"]) for r in rows} == pytest.approx(doc["a0"], abs=5e-7)
    assert sorted(doc["operating"]["activations"]) == sorted(_labels())
