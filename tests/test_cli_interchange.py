"""Command line: --model in every format, --no-muscles, the Table 4 muscle list, unit-tagged
simulation CSV, --version, and help with defaults and examples."""
import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from pilotbdft import __version__
from pilotbdft.cli import build_parser, main
from pilotbdft.cli.muscles import TABLE4
from pilotbdft.io.netcdf import parse_column, read_csv, read_netcdf
from pilotbdft.pilot.params import load_pilot

OSIM = Path(__file__).resolve().parent / "data" / "opensim" / "MOBL_ARMS_41.osim"


def _options(parser, prefix=()):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _options(sp, (*prefix, name))
        elif a.option_strings and a.dest != "help":
            yield " ".join(prefix), a


def test_every_option_has_help_and_defaults_are_shown(capsys):
    missing = [f"{cmd} {a.option_strings[-1]}" for cmd, a in _options(build_parser()) if not a.help]
    assert not missing
    with pytest.raises(SystemExit):
        main(["bdft", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 0.8:8:20)" in text and "(default: operating_point)" in text
    assert "(default: None)" not in text and "(default: False)" not in text


def test_version_and_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"pilotbdft {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "pilotbdft bdft --out results" in out


def test_muscles_lists_table4_numbers_and_names(capsys):
    assert main(["muscles"]) == 0
    out = capsys.readouterr().out
    rows = {int(ln.split()[0]): ln for ln in out.splitlines()
            if ln[:2].strip().isdigit() and "(chapter" not in ln and ln.split()[1] in
            {v[0] for v in TABLE4.values()}}
    assert sorted(rows) == list(range(1, 17))
    p = load_pilot()
    for n, (abbrev, name, between) in TABLE4.items():
        m = p.muscle(n)
        assert rows[n].split()[1] == abbrev == m.abbrev
        assert name in rows[n] and between in rows[n] and "+".join(m.mobl_names) in rows[n]


def test_model_in_every_format(tmp_path, capsys):
    dest = tmp_path / "pilot.json"
    assert main(["model", "export", "--out", str(dest)]) == 0
    tables = []
    for model in [None, str(dest)] + ([str(OSIM)] if OSIM else []):
        capsys.readouterr()
        assert main(["muscles"] + (["--model", model] if model else [])) == 0
        tables.append([ln.split()[:4] for ln in capsys.readouterr().out.splitlines()
                       if ln[:2].strip().isdigit() and "-" in ln.split()[2]])
    assert tables[1] == tables[0]                        # JSON: the same muscles, same numbers
    if OSIM:                                             # OpenSim: same names, f0 to 0.1 N
        assert [r[:3] for r in tables[2]] == [r[:3] for r in tables[0]]
        assert np.allclose([float(r[3]) for r in tables[2]], [float(r[3]) for r in tables[0]], atol=0.051)
    assert main(["muscles", "--model", str(tmp_path / "nope.yaml")]) == 2
    assert "unknown model format" in capsys.readouterr().err


def test_no_muscles_builds_the_passive_system(capsys):
    """`graph --no-muscles` draws exactly the model built with muscles=False (every
    element and bond, checked against it), and that model is the full one minus each
    muscle's elements and bonds."""
    from pilotbdft.pilot.assembly import build_pilot_model
    from test_cli import assert_dot_is_the_model
    assert main(["graph", "--no-muscles"]) == 0
    passive = build_pilot_model(muscles=False)
    assert_dot_is_the_model(capsys.readouterr().out, passive.model)
    full = build_pilot_model()
    muscle_names = {mu["name"] for mu in full.muscles}
    extra = set(full.model.elements) - set(passive.model.elements)
    assert extra and all(any(mu in n for mu in muscle_names) for n in extra)
    assert not passive.muscles and passive.equations().nx == full.equations().nx - 4 * len(full.muscles)


def test_simulate_csv_names_the_stick_angle_with_units(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--duration", "0.02", "--stick-angle0", "0.01", "--out", str(out)]) == 0
    header = (out / "simulation.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time_s", "stick.J_axis_nms", "stick_angle_rad"]
    assert len(header) == len(set(header))
    frame = read_csv(out / "simulation.csv")
    units = frame.attrs["units"]
    assert units["time"] == "s" and units["stick_angle"] == "rad"
    assert units["humerus.position_x"] == "m" and units["m01_PECM2.tension"] == "N"
    assert units["shoulder.rotation_x"] == "rad" and parse_column("m01_PECM2.a") == ("m01_PECM2.a", "1")
    assert frame["stick_angle"].iloc[0] == pytest.approx(0.01)


def test_simulate_netcdf_carries_units(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--no-muscles", "--duration", "0.02", "--format", "netcdf",
                 "--out", str(out)]) == 0
    ds = read_netcdf(out / "simulation.nc")
    assert ds["state:stick.spring"].attrs["units"] == "rad"
    assert all("units" in ds[v].attrs for v in ds.variables)


@pytest.mark.slow
def test_bdft_no_muscles_writes_a_self_describing_netcdf(tmp_path):
    out = tmp_path / "b"
    assert main(["bdft", "--no-muscles", "--kp", "0", "--alpha", "1", "--freqs", "1,3",
                 "--out", str(out)]) == 0
    ds = read_netcdf(out / "bdft.nc")
    assert ds["pilot"].values.tolist() == [1, 0] and ds["kp"].dtype.kind == "f"
    assert ds["gain"].attrs["units"] == "rad/(m/s^2)" and "a0" not in ds
    assert json.loads((out / "summary.json").read_text())["settings"][0]["a0"] is None
