"""Every result file a job writes says which run wrote it (issue 29): the CF ``history`` line
(date, the job or command, the pilotbdft version) and the job's inputs hash, in netCDF and
Zarr attributes and in JSON documents; and a job run on an imported OpenSim model carries
the model's import report in the same places.

The hash a file records is compared with the one the job's own ``inputs_hash`` gives for
the same arguments, computed apart from the run; and with the hash of other arguments
(another frequency, another output folder) to see that it names what was computed, not
where it went."""
from __future__ import annotations

import datetime as dt
import json
import re
from pathlib import Path

import pytest
import xarray as xr

from pilotbdft import __version__
from pilotbdft.jobs import Activations, Outputs, PILOT_SETTINGS
from pilotbdft.jobs.bdft import run_bdft
from pilotbdft.jobs.linearize import StateSpaceOptions, run_linearize
from pilotbdft.jobs.simulate import Scenario, run_simulation

OSIM = Path(__file__).parent / "data" / "opensim" / "MOBL_ARMS_41.osim"
A0 = Activations(a0=0.05)
HISTORY = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00): (.+) \(pilotbdft (\S+)\)$")


def _attrs(path: Path) -> dict:
    """Global attributes of a netCDF file or Zarr store, or the provenance keys of a JSON
    document (an xarray dict form keeps them under ``attrs``); None for a JSON list."""
    if path.suffix == ".nc":
        with xr.open_dataset(path, engine="h5netcdf", decode_times=False) as ds:
            return dict(ds.attrs)
    if path.suffix == ".zarr":
        return dict(xr.open_zarr(path, consolidated=False, decode_times=False).attrs)
    doc = json.loads(path.read_text())
    return doc.get("attrs", doc) if isinstance(doc, dict) else None


def _check_history(text: str, job: str):
    """The last line: a UTC timestamp of the last minutes, the job, this version."""
    m = HISTORY.match(str(text).splitlines()[-1])
    assert m, text
    when = dt.datetime.fromisoformat(m.group(1))
    assert abs((dt.datetime.now(dt.timezone.utc) - when).total_seconds()) < 3600
    assert m.group(2) == f"pilotbdft.jobs.{job}" and m.group(3) == __version__


def _result_files(folder: Path) -> list:
    return sorted(p for p in folder.iterdir() if p.suffix in (".nc", ".zarr", ".json"))


@pytest.fixture(scope="module")
def bdft_run(tmp_path_factory):
    """One pilot setting at one frequency, a0 fixed; exports to Zarr and JSON as well."""
    out = tmp_path_factory.mktemp("bdft")
    outputs = Outputs(out, exports=(out / "extra.zarr", out / "extra.json"), plots=False)
    run_bdft(outputs, [2.0], PILOT_SETTINGS[:1], activations=A0)
    return out, run_bdft.inputs_hash(out, [2.0], PILOT_SETTINGS[:1], activations=A0)


def _check_folder(folder: Path, job: str, expected: str, must=()) -> dict:
    """Every netCDF, Zarr and JSON file of `folder` names the job and has its hash (every
    JSON file is an object, summary.json too)."""
    files = {p.name: _attrs(p) for p in _result_files(folder)}
    assert set(must) <= set(files), sorted(files)
    for name, attrs in files.items():
        assert attrs is not None, name
        _check_history(attrs["history"], job)
        assert attrs["inputs_sha256"] == expected, name
    return files


def test_bdft_files_carry_history_and_the_jobs_hash(bdft_run):
    out, expected = bdft_run
    files = _check_folder(out, "run_bdft", expected, ("bdft.nc", "extra.zarr", "extra.json"))
    for name in ("bdft.nc", "extra.zarr", "extra.json"):
        assert files[name]["inputs_sha256"] == expected, name
        assert "opensim_import" not in files[name], name


def test_the_hash_names_the_inputs_not_the_folder(bdft_run, tmp_path):
    out, expected = bdft_run
    assert run_bdft.inputs_hash(tmp_path / "elsewhere", [2.0], PILOT_SETTINGS[:1],
                                activations=A0) == expected
    assert run_bdft.inputs_hash(out, [3.0], PILOT_SETTINGS[:1], activations=A0) != expected
    assert run_bdft.inputs_hash(out, [2.0], PILOT_SETTINGS[:1],
                                activations=Activations(a0=0.06)) != expected


def test_linearize_json(tmp_path):
    """A job whose result is a JSON document (io.files.write_json)."""
    lin = dict(setting=PILOT_SETTINGS[0], activations=A0, options=StateSpaceOptions(), check=False)
    run_linearize(out=tmp_path / "lin", **lin)
    expected = run_linearize.inputs_hash(out=tmp_path / "other", **lin)
    _check_folder(tmp_path / "lin", "run_linearize", expected, ("linearize.json",))
    assert expected != run_linearize.inputs_hash(out=tmp_path, **{**lin, "setting": PILOT_SETTINGS[1]})


def test_simulation_nc(tmp_path):
    """A job that writes its own netCDF (io.netcdf.write_netcdf)."""
    sim = dict(scenario=Scenario(duration=0.05), fmt="netcdf")
    run_simulation(Outputs(tmp_path / "sim", plots=False), **sim)
    _check_folder(tmp_path / "sim", "run_simulation", run_simulation.inputs_hash(tmp_path, **sim),
                  ("simulation.nc",))


def test_outside_a_job_files_name_no_job(tmp_path):
    """A dataset written by hand (no job running): history, a hash of the file's own
    inputs, and a JSON document without run keys."""
    from pilotbdft.io.files import write_json
    from pilotbdft.io.writers import write
    ds = xr.Dataset({"gain": ("frequency", [0.1])}, coords={"frequency": [1.0]})
    attrs = _attrs(write(ds, tmp_path / "a.nc"))
    assert HISTORY.match(attrs["history"]).group(2) == "pilotbdft"
    assert len(attrs["inputs_sha256"]) == 64
    write_json(tmp_path / "b.json", {"x": 1.0})
    assert json.loads((tmp_path / "b.json").read_text()) == {"x": 1.0}


@pytest.mark.skipif(not OSIM.is_file(), reason=f"reference model {OSIM} missing")
def test_a_job_on_an_imported_model_carries_its_import_report(tmp_path):
    from pilotbdft.io.opensim import load_opensim, opensim_data
    report = opensim_data(OSIM)["meta"]["opensim_import"]["summary"]
    params = load_opensim(OSIM, quiet=True)
    sim = dict(params=params, scenario=Scenario(duration=0.05), fmt="netcdf")
    run_simulation(Outputs(tmp_path / "sim", plots=False), **sim)
    attrs = _attrs(tmp_path / "sim" / "simulation.nc")
    assert attrs["opensim_import"] == report
    assert report.startswith(f"OpenSim import of {OSIM.name}")
    assert attrs["inputs_sha256"] == run_simulation.inputs_hash(tmp_path, **sim)
    from pilotbdft.io.files import write_json
    from pilotbdft.io.provenance import recorded
    from pilotbdft.io.writers import write

    @recorded("toy")
    def toy(out, params):   # a job that writes a JSON document and a dataset as JSON
        write_json(out / "doc.json", {"x_m": 1.0})
        write(xr.Dataset({"gain": ("frequency", [0.1])}, coords={"frequency": [1.0]}),
              out / "ds.json")

    toy(tmp_path, params)
    for name in ("doc.json", "ds.json"):
        attrs = _attrs(tmp_path / name)
        assert attrs["opensim_import"] == report, name
        assert attrs["inputs_sha256"] == toy.inputs_hash(tmp_path / "x", params), name
    assert toy.inputs_hash(tmp_path, params) != toy.inputs_hash(tmp_path, None)
