"""Every file the commands write passes the field's own validators: each netCDF file passes
the CF-1.8 compliance checker (IOOS compliance-checker, its bundled standard-name table, no
network) with no error and carries history and the inputs hash (so does every Zarr store
and JSON table); every unit written is in the one table `io.units.UNITS`, whose entries
parse in UDUNITS (cf-units) with their SI value; every JSON file is strict, holds no
absolute path and keys its vectors by muscle name; every export of a `bdft` run has the same file mode (issue 29)."""
from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from pilotbdft.cli import main

pytest.importorskip("compliance_checker", reason="compliance-checker is in the test extra")
cf_units = pytest.importorskip("cf_units", reason="cf-units comes with compliance-checker")

# command -> its arguments (the smallest runs that write every file of the command)
COMMANDS = {
    "bdft": ["bdft", "--a0", "0.05", "--freqs", "1,2", "--no-bare"],
    "study": ["study", "--a0", "0.05", "--freqs", "1,2", "--kp", "0.5", "--alpha", "1"],
    "rpc": ["rpc", "--a0", "0.05", "--kp", "0.5", "--alpha", "1"],
    "describing": ["rpc", "--describing", "--a0", "0.05", "--amplitudes", "0.05,1",
                   "--freqs", "1,2", "--gearing", "1"],
    "population": ["population", "--n", "2", "--freqs", "1,2", "--a0", "0.05",
                   "--scheduler", "inline"],
    "simulate": ["simulate", "--duration", "0.05", "--format", "netcdf"],
    "rpc_population": ["rpc", "--population", "2", "--a0", "0.05"],
}
# the other commands that write netCDF, slower (a minute or more together): under the slow marker
SLOW_NC = {"map": (["rpc", "--map", "--a0", "0.05", "--kp", "0.5", "--alpha", "1"], "margin_map.nc"),
           "sensitivity": (["sensitivity", "--a0", "0.05", "--freqs", "2"], "sensitivity.nc"),
           "tasks": (["tasks"], "tasks.nc")}
# every .nc each command must write
EXPECTED_NC = {"bdft": ["bdft.nc"], "study": ["study.nc"], "rpc": ["loop.nc"],
               "describing": ["describing.nc"], "population": ["envelope.nc"],
               "simulate": ["simulation.nc"], "rpc_population": ["population_margins.nc"]}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """The output folder of each command, run once for the module."""
    root = tmp_path_factory.mktemp("validators")
    folders = {}
    for name, argv in COMMANDS.items():
        folders[name] = root / name
        assert main([*argv, "--out", str(folders[name])]) == 0, name
    return folders


def _files(outputs, pattern):
    return [(name, p) for name, folder in outputs.items() for p in sorted(folder.rglob(pattern))
            if "population.zarr" not in p.parts]


def _cf_errors(path, tmp_path) -> list:
    """The messages of the compliance checker's errors (high priority) on `path`."""
    from compliance_checker.runner import CheckSuite, ComplianceChecker
    CheckSuite.load_all_available_checkers()
    report = tmp_path / f"{path.stem}.json"
    ComplianceChecker.run_checker(str(path), ["cf:1.8"], 0, "normal",
                                  output_filename=str(report), output_format="json")
    result = json.loads(report.read_text())["cf:1.8"]
    return [m for e in result["high_priorities"] for m in e["msgs"]]


def test_every_command_writes_its_netcdf(outputs):
    for name, files in EXPECTED_NC.items():
        for f in files:
            assert (outputs[name] / f).is_file(), f"{name} did not write {f}"


@pytest.mark.parametrize("name", list(EXPECTED_NC))
def test_netcdf_passes_cf_checker(outputs, name, tmp_path):
    for _, path in _files({name: outputs[name]}, "*.nc"):
        assert _cf_errors(path, tmp_path) == [], path.name


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SLOW_NC))
def test_netcdf_of_the_slower_commands_passes_cf_checker(name, tmp_path):
    from pilotbdft.io.units import UNITS
    argv, nc = SLOW_NC[name]
    assert main([*argv, "--out", str(tmp_path / name)]) == 0
    assert _cf_errors(tmp_path / name / nc, tmp_path) == [], nc
    found = [(w, u) for w, u in _written_units({name: tmp_path / name}) if w.startswith(nc)]
    assert found and [(w, u) for w, u in found if u not in UNITS] == []


def test_netcdf_provenance_and_udunits(outputs):
    import xarray as xr
    for name, path in _files(outputs, "*.nc"):
        with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as ds:
            attrs = ds.attrs
            assert attrs["Conventions"] == "CF-1.8", path
            assert "pilotbdft" in attrs["history"] and COMMANDS[name][0] in attrs["history"], path
            assert len(attrs["inputs_sha256"]) == 64, path
            assert "axis" not in attrs, path
            for var in ds.variables.values():
                if var.dtype.kind in "OUS":
                    assert "units" not in var.attrs, (path, var.name)
                    continue
                cf_units.Unit(var.attrs["units"])   # raises on a unit UDUNITS cannot parse


# ------------------------------------------------------------------- the units table
def test_every_unit_of_the_table_is_udunits_and_its_si_value():
    """Each unit parses in UDUNITS and is the stated multiple of its SI base expression
    (the SI definitions: degree = pi/180 rad, N = kg m s^-2, ...), so a unit that UDUNITS
    reads differently from the table fails here."""
    from pilotbdft.io.units import ALIASES, UNITS, udunits
    for unit, entry in UNITS.items():
        u, si = cf_units.Unit(unit), cf_units.Unit(entry.si)
        if " since " in unit:
            assert cf_units.Unit(unit, calendar="standard").is_time_reference(), unit
            assert unit.split(" since ")[0] == entry.si, unit
            continue
        assert u.is_convertible(si), (unit, entry.si)
        assert u.convert(1.0, si) == pytest.approx(entry.factor, rel=1e-12), unit
        assert udunits(unit) == unit, unit
    assert set(ALIASES.values()) <= set(UNITS)
    assert udunits("deg cyclic/rad stick") in UNITS


def test_the_producers_units_are_in_the_table():
    """The units the writers fill in (netCDF variables, CSV tags, the bdft summary)."""
    from pilotbdft.io.netcdf import UNIT_TAGS, VARIABLES
    from pilotbdft.io.units import UNITS, udunits
    from pilotbdft.jobs.bdft import SUMMARY_UNITS
    written = [u for u, _ in VARIABLES.values()] + list(UNIT_TAGS) + list(SUMMARY_UNITS.values())
    assert sorted({udunits(u) for u in written} - set(UNITS)) == []


def _json_units(obj, found, where=""):
    """Every value of a ``units`` map or a ``unit`` entry of a JSON document."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in ("units", "unit") and isinstance(v, str):
                found.append((where, v))
            elif k == "units" and isinstance(v, dict):
                found.extend((f"{where}.{n}", u) for n, u in v.items() if isinstance(u, str))
            else:
                _json_units(v, found, f"{where}.{k}")
    elif isinstance(obj, list):
        for v in obj:
            _json_units(v, found, f"{where}[]")


def _results(folder) -> list:
    """The result files of a folder: netCDF, JSON and Zarr stores (not the files inside)."""
    return [p for p in sorted(folder.rglob("*"))
            if p.suffix in (".nc", ".json", ".zarr") and not any(q.endswith(".zarr") for q in p.parent.parts)]


def _written_units(outputs) -> list:
    import xarray as xr
    found = []
    for name, folder in outputs.items():
        for path in _results(folder):
            if path.suffix == ".nc":
                with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as ds:
                    found += [(f"{path.name}:{n}", v.attrs["units"]) for n, v in ds.variables.items()
                              if "units" in v.attrs]
            elif path.suffix == ".zarr":
                ds = xr.open_zarr(path, consolidated=False, decode_times=False)
                found += [(f"{path.name}:{n}", v.attrs["units"]) for n, v in ds.variables.items()
                          if "units" in v.attrs]
            elif path.suffix == ".json":
                _json_units(json.loads(path.read_text()), found, f"{name}/{path.name}")
    return found


def test_every_unit_written_is_in_the_table(outputs):
    """Each unit in a netCDF, Zarr or JSON file the commands wrote is a key of the table
    (and so parses in UDUNITS, by the test above)."""
    from pilotbdft.io.units import UNITS
    found = _written_units(outputs)
    assert len(found) > 50 and {u for _, u in found} >= {"Hz", "rad/(m/s^2)", "degree", "1"}
    assert [(w, u) for w, u in found if u not in UNITS] == []


def test_every_result_file_names_its_run(outputs):
    """history (the command, this version) and the inputs hash in the attributes of every
    netCDF file and Zarr store and in every JSON document that is a table; the population
    store's hash is that of the job, and envelope.nc (written after it) carries it too."""
    import xarray as xr
    from pilotbdft import __version__
    seen = {}
    for name, folder in outputs.items():
        for path in _results(folder):
            if path.suffix == ".zarr":
                attrs = dict(xr.open_zarr(path, consolidated=False).attrs)
            elif path.suffix == ".json":
                attrs = json.loads(path.read_text())   # every JSON a command writes is an object
            else:
                with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as ds:
                    attrs = dict(ds.attrs)
            line = attrs["history"].splitlines()[-1]
            assert f"pilotbdft {COMMANDS[name][0]} " in line and f"(pilotbdft {__version__})" in line, path
            assert len(attrs["inputs_sha256"]) == 64, path
            seen.setdefault(name, {})[path.name] = attrs["inputs_sha256"]
    assert seen["population"]["population.zarr"] == seen["population"]["envelope.nc"]
    for name in ("rpc", "describing", "rpc_population"):   # one job: one hash in all its files
        assert len(set(seen[name].values())) == 1, seen[name]


def test_simulation_time_is_a_cf_time_coordinate(outputs):
    """CF 4.4: "s since <epoch>" with a calendar; decoded by a CF reader (xarray), it gives
    back the simulated seconds (0, 5 ms, ... 50 ms: the 200 Hz output grid)."""
    import numpy as np
    import xarray as xr
    path = outputs["simulate"] / "simulation.nc"
    with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as raw:
        t = raw["time"]
        assert (t.attrs["standard_name"], t.attrs["axis"], t.attrs["calendar"]) == ("time", "T", "standard")
        assert cf_units.Unit(t.attrs["units"], calendar="standard").is_time_reference()
        seconds = t.values
    with xr.open_dataset(path, engine="h5netcdf") as decoded:
        epoch = np.datetime64(t.attrs["units"].split(" since ")[1].replace(" ", "T"))
        back = (decoded["time"].values - epoch) / np.timedelta64(1, "s")
    np.testing.assert_allclose(back, seconds, rtol=0, atol=1e-9)
    np.testing.assert_allclose(seconds, np.linspace(0, 0.05, seconds.size), atol=1e-12)


def _raise_constant(name):
    raise ValueError(f"not strict JSON: {name}")


def _vectors_keyed(obj, where=""):
    """No list of 16 numbers (one per muscle) outside a mapping keyed by muscle name."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _vectors_keyed(v, f"{where}.{k}")
    elif isinstance(obj, list):
        numbers = obj and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obj)
        assert not (numbers and len(obj) == 16), f"unnamed per-muscle vector at {where}"
        for i, v in enumerate(obj):
            _vectors_keyed(v, f"{where}[{i}]")


def _no_absolute_path(obj, where=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            _no_absolute_path(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _no_absolute_path(v, f"{where}[{i}]")
    elif isinstance(obj, str):
        assert not os.path.isabs(obj.split()[0] if obj.split() else obj) and \
            str(Path.home()) not in obj and "/tmp/" not in obj, f"absolute path at {where}: {obj}"


def test_json_strict_relative_and_named(outputs):
    files = _files(outputs, "*.json")
    assert {n for n, _ in files} >= {"bdft", "rpc", "describing"}
    for name, path in files:
        doc = json.loads(path.read_text(), parse_constant=_raise_constant)
        _no_absolute_path(doc, f"{name}/{path.name}")
        _vectors_keyed(doc, f"{name}/{path.name}")


def test_bdft_exports_share_one_mode(outputs):
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in outputs["bdft"].iterdir()
             if p.is_file()}
    assert len(set(modes.values())) == 1, modes
    umask = os.umask(0)
    os.umask(umask)
    assert set(modes.values()) == {0o666 & ~umask}, modes


def test_every_file_of_every_command_has_the_mode_of_an_ordinary_file(outputs):
    """0666 under the umask: every file each command wrote (its exports, the result store,
    the files inside a Zarr store), none left at mkstemp's 0600."""
    umask = os.umask(0)
    os.umask(umask)
    modes = {f"{name}/{p.relative_to(folder)}": stat.S_IMODE(p.stat().st_mode)
             for name, folder in outputs.items() for p in folder.rglob("*") if p.is_file()}
    assert len(modes) > 30
    assert {k: oct(m) for k, m in modes.items() if m != 0o666 & ~umask} == {}


@pytest.mark.slow
def test_claims_json_is_strict(tmp_path):
    """claims writes no netCDF; its JSON (about a minute of optimisation) is strict too."""
    out = tmp_path / "claims"
    assert main(["claims", "--no-harmonics", "--readings", "default", "--out", str(out)]) == 0
    files = sorted(out.glob("*.json"))
    assert {p.name for p in files} >= {"claims.json", "claims_numbers.json"}
    for path in files:
        doc = json.loads(path.read_text(), parse_constant=_raise_constant)
        _no_absolute_path(doc, path.name)
        _vectors_keyed(doc, path.name)
        assert len(doc["inputs_sha256"]) == 64 and "pilotbdft claims " in doc["history"], path.name
