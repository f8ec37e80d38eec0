"""The command line end to end: files written, their contents checked against the data
file and against closed-form physics, and user errors reported as one line + exit 2."""
from __future__ import annotations

import csv
import json
import math
import re
import tomllib

import numpy as np
import pytest
from matplotlib.image import imread

from _stderr import error_line
from pilotbdft.cli import main
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE, load_pilot

# analysis.native's lines: compiling ..., still compiling ..., compiled ... in N s


def _png_ok(path):
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    flat = img.reshape(-1, img.shape[2])
    assert np.std(flat) > 0.02                      # not a blank canvas
    assert len(np.unique(flat[::7], axis=0)) > 20   # lines, text, colours


def _raw_toml():
    with open(DEFAULT_PILOT_FILE, "rb") as fh:
        return tomllib.load(fh)


# ----------------------------------------------------------------------------- bdft


def test_the_command_lines_default_settings_are_the_jobs():
    """The parser's copy of the chapter's two settings (kept free of job imports) is the
    jobs' PILOT_SETTINGS."""
    from pilotbdft.cli._common import DEFAULT_SETTINGS
    from pilotbdft.jobs import PILOT_SETTINGS
    assert DEFAULT_SETTINGS == [(s.kp, s.alpha) for s in PILOT_SETTINGS]
    assert all(s.kv == 0.0 for s in PILOT_SETTINGS)


def test_bdft_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["bdft", "--a0", "0.05", "--freqs", "1,3", "--out", str(out)]) == 0
    for name in ("bdft.csv", "spectra.csv", "bdft.png", "spectrogram.png"):
        assert (out / name).is_file(), name
    _png_ok(out / "bdft.png")
    _png_ok(out / "spectrogram.png")
    with (out / "bdft.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {"frequency_hz", "gain_rad_per_mps2", "phase_deg", "setting"} <= set(rows[0])
    # the chapter's two settings and the bare stick, at 1 and 3 Hz each
    settings = sorted({r["setting"] for r in rows})
    assert settings == sorted(["kp=0.5, alpha=1", "kp=1.25, alpha=5", "bare stick"])
    assert len(rows) == 6 and all(r["converged"] == "True" for r in rows)
    # the bare-stick rows against the closed-form hinge response
    # J_p th'' + c th' + (k + m g_y h) th = -m h a  (see test_bdft for the derivation)
    p = load_pilot()
    st = p.stick
    m = st.lever_mass + st.grip_mass
    com, inertia = np.asarray(st.lever_com), np.asarray(st.lever_inertia)
    Jp = inertia[0, 0] + m * (com[1] ** 2 + com[2] ** 2)
    k = st.spring + p.gravity[1] * m * com[1]
    for r in rows:
        if r["setting"] != "bare stick":
            continue
        w = 2 * math.pi * float(r["frequency_hz"])
        G = -m * com[1] / (k - Jp * w ** 2 + 1j * st.damping * w)
        # 1 m/s^2 gives <= 0.03 rad here: the cos/sin of the lever arms stay within 0.1 %
        assert float(r["gain_rad_per_mps2"]) == pytest.approx(abs(G), rel=2e-3)
        assert float(r["phase_deg"]) == pytest.approx(math.degrees(np.angle(G)), abs=0.2)
    # spectra: one row per (setting, frequency, order), amplitudes in rad
    with (out / "spectra.csv").open() as fh:
        spec = list(csv.DictReader(fh))
    at_f = [s for s in spec if s["setting"] == "bare stick" and float(s["frequency_hz"]) == 1.0]
    fund = [s for s in at_f if float(s["order"]) == 1.0]
    gain_1hz = next(float(r["gain_rad_per_mps2"]) for r in rows
                    if r["setting"] == "bare stick" and float(r["frequency_hz"]) == 1.0)
    assert len(fund) == 1 and float(fund[0]["amplitude_rad"]) == pytest.approx(gain_1hz, rel=1e-3)


@pytest.mark.parametrize("argv, needle", [
    (["--freqs", "0:8:5"], "--freqs"),
    (["--freqs", ""], "--freqs"),
    (["--amplitude", "-1"], "--amplitude"),
    (["--alpha", "0"], "--alpha"),
    (["--model", "nonexistent.toml"], "nonexistent.toml"),
])
def test_bdft_bad_input_before_any_work(tmp_path, capsys, argv, needle):
    assert main(["bdft", "--a0", "0.05", "--freqs", "1", "--out", str(tmp_path / "o")]
                + argv) == 2
    error_line(capsys.readouterr().err, needle)
    assert not (tmp_path / "o" / "bdft.csv").exists()


def _a0_file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("spec", [
    "2.0",
    "0.1,0.2",                                                  # 2 values for 16 muscles
    ("bad.csv", "number,muscle,a0\n1,PECM2,abc\n"),
    ("bad.json", "{not json"),
])
def test_bdft_bad_activations(tmp_path, capsys, spec):
    a0 = _a0_file(tmp_path, *spec) if isinstance(spec, tuple) else spec
    assert main(["bdft", "--a0", a0, "--freqs", "1", "--no-bare",
                 "--out", str(tmp_path / "o")]) == 2
    error_line(capsys.readouterr().err, "--a0")


def test_a0_files_reach_the_model(tmp_path, capsys):
    """A JSON list, a JSON {"a0": [...]} and the CSV written by `optimize` all set the
    16 activations: with kp = kv = 0 each muscle's activation output is its a0 exactly.
    (A top-level JSON list once raised TypeError out of the CLI; fixed in this session.)"""
    a0 = np.round(np.linspace(0.02, 0.32, 16), 6)
    labels = [m.label for m in load_pilot().enabled_muscles]
    files = [_a0_file(tmp_path, "list.json", json.dumps(a0.tolist())),
             _a0_file(tmp_path, "dict.json", json.dumps({"a0": a0.tolist()})),
             _a0_file(tmp_path, "a0.csv", "number,muscle,a0\n" + "".join(
                 f"{i + 1},{lab},{v:.6f}\n" for i, (lab, v) in enumerate(zip(labels, a0))))]
    from pilotbdft.pilot.assembly import build_pilot_model
    names = [m["name"] for m in build_pilot_model().muscles]
    for k, f in enumerate(files):
        out = tmp_path / f"sim{k}"
        assert main(["simulate", "--duration", "0.05", "--a0", f, "--out", str(out)]) == 0
        with (out / "simulation.csv").open() as fh:
            row = next(csv.DictReader(fh))
        got = np.array([float(row[f"{n}.a"]) for n in names])
        assert np.allclose(got, a0, rtol=0, atol=1e-12), f
    # and a list of the wrong length is a user error
    bad = _a0_file(tmp_path, "short.json", json.dumps([0.1] * 15))
    assert main(["simulate", "--duration", "0.05", "--a0", bad, "--out", str(tmp_path / "x")]) == 2
    error_line(capsys.readouterr().err, "--a0")


# ----------------------------------------------------------------------------- model


def test_model_show(capsys):
    assert main(["model", "show"]) == 0
    out = capsys.readouterr().out
    raw = _raw_toml()
    joints = [ln for ln in out.splitlines()
              if re.match(r"^\s+(shoulder|elbow|wrist)\s+\S+->\S+ stiffness", ln)]
    assert len(joints) == len(raw["joints"]) == 3
    enabled = [m["label"] for m in raw["muscles"] if m.get("enabled", True)]
    mline = re.search(r"^muscles: (\d+) \((.*)\)$", out, re.M)
    assert int(mline.group(1)) == len(enabled) == 16
    assert mline.group(2).split(", ") == enabled
    assert re.search(r"\b104 states\b", out)


def test_model_export_json_is_si(tmp_path, capsys):
    # a data file written in other units: grams, centimetres, degrees
    text = DEFAULT_PILOT_FILE.read_text()
    text, n1 = re.subn(r'(\[bodies\.humerus\][^\[]*?mass = \{ value = )1\.99757, unit = "kg"',
                       r'\g<1>1997.57, unit = "g"', text, flags=re.S)
    text, n2 = re.subn(r'^length = \{ value = 0\.5, unit = "m"', 'length = { value = 50.0, unit = "cm"',
                       text, flags=re.M)
    assert n1 == 1 and n2 == 1
    model = tmp_path / "units.toml"
    model.write_text(text)
    dest = tmp_path / "model.json"
    assert main(["model", "export", "--format", "json", "--model", str(model),
                 "--out", str(dest)]) == 0
    doc = json.loads(dest.read_text())
    assert doc["schema"] == "pilotbdft/pilot-model" and doc["schema_version"] == 1
    data = doc["resolved"]                   # the model in SI units
    assert {"bodies", "joints", "muscles"} <= set(data)
    raw = _raw_toml()
    assert data["bodies"]["humerus"]["mass"] == pytest.approx(1.99757, rel=1e-12)
    assert data["stick"]["length"] == pytest.approx(0.5, rel=1e-12)
    # posture angles are given in degrees in the file: exported in radians
    for key in ("shoulder_flexion", "elbow_flexion"):
        assert raw["posture"][key]["unit"] == "deg"
        assert data["posture"]["angles"][key] == pytest.approx(math.radians(raw["posture"][key]["value"]))
    assert set(data["joints"]) == {"shoulder", "elbow", "wrist"}
    assert data["joints"]["shoulder"]["stiffness"] == raw["joints"]["shoulder"]["stiffness"]["value"]
    assert len([m for m in data["muscles"] if m["enabled"]]) == 16
    f0 = {m["label"]: m["f0"] for m in data["muscles"]}
    assert f0["PECM2"] == 658.3 and f0["BIC"] == pytest.approx(841.9, abs=0.05)
    # the input part keeps the file's own units, and the export reads back through --model
    assert doc["input"]["bodies"]["humerus"]["mass"] == {**raw["bodies"]["humerus"]["mass"],
                                                         "value": 1997.57, "unit": "g"}
    assert main(["muscles", "--model", str(dest)]) == 0
    # and to stdout without --out
    capsys.readouterr()
    assert main(["model", "export", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["resolved"]["bodies"]["humerus"]["mass"] == 1.99757


def test_muscles_table(capsys):
    assert main(["muscles"]) == 0
    out = capsys.readouterr().out
    rows = [ln.split() for ln in out.splitlines() if re.match(r"^\s*\d+\s+\S+\s+\S+-\S+\s", ln)]
    assert len(rows) == 16
    assert [int(r[0]) for r in rows] == list(range(1, 17))
    for r in rows:
        f0, l_ref, l_norm, passive = float(r[3]), float(r[5]), float(r[6]), float(r[7])
        assert l_norm == l_ref                     # reference normalisation: x = 1 at rest
        # f0 f3(1) with f3 typed from eq. (40): 1.3 atan(0.1 (1 - 0.22)^10)
        assert passive == pytest.approx(f0 * 1.3 * math.atan(0.1 * 0.78 ** 10), abs=2e-3)


def assert_dot_is_the_model(dot, model):
    """The DOT text draws exactly the model: one node per element labelled kind:name, one
    edge per bond from its tail element to its head element (labelled with the bond's
    name), and one edge per signal link, nothing else."""
    import re
    assert dot.lstrip().startswith("digraph") and dot.count("{") == dot.count("}")
    nodes = dict(re.findall(r'^\s*"([^"]+)" \[label="([^"]+)"', dot, re.M))
    edges = re.findall(r'^\s*"([^"]+)" -> "([^"]+)" \[(?:label="([^" ]+)(?: \[(\d+)\])?", dir=both)?', dot, re.M)
    assert nodes == {el.name: f"{el.kind}:{el.name}" for el in model.elements.values()}
    bonds = {lab: (t, h, int(size or 1)) for t, h, lab, size in edges if lab}
    assert bonds == {b.name: (b.tail.element.name, b.head.element.name, b.size) for b in model.bonds}
    assert len(edges) == len(model.bonds) + len(model.signals)


def test_graph_dot(tmp_path, capsys):
    """`graph --out` writes the bond graph of the default pilot, checked element by
    element and bond by bond against the model built here."""
    dest = tmp_path / "x.dot"
    assert main(["graph", "--out", str(dest)]) == 0
    from pilotbdft.pilot.assembly import build_pilot_model
    assert_dot_is_the_model(dest.read_text(), build_pilot_model().model)


def test_curves_png_smoke(tmp_path, capsys):
    """Smoke test: the command writes a non-blank PNG (the curves themselves are checked
    against eq. (40) in test_physiology.py)."""
    dest = tmp_path / "sub" / "x.png"
    assert main(["curves", "--out", str(dest)]) == 0
    _png_ok(dest)


def test_simulate_csv_equals_netcdf(tmp_path, capsys):
    """The default CSV and the netCDF output of the same run hold the same numbers, number
    for number: the netCDF variables flattened component by component (in file order)
    are the CSV's columns, each named after its variable (the stick spring's angle is
    `stick_angle_rad`). (Early in this session the CSV path died with a 23 PiB
    ArrayMemoryError from Dataset.to_dataframe(); since fixed by cli._flat_csv.)"""
    import xarray as xr
    outs = {fmt: tmp_path / fmt for fmt in ("csv", "netcdf")}
    assert main(["simulate", "--duration", "0.5", "--out", str(outs["csv"])]) == 0
    assert main(["simulate", "--duration", "0.5", "--format", "netcdf", "--out", str(outs["netcdf"])]) == 0
    for out in outs.values():
        _png_ok(out / "simulation.png")
    with (outs["csv"] / "simulation.csv").open() as fh:
        rows = list(csv.reader(fh))
    header, table = rows[0], np.array(rows[1:], float)
    # seconds as stored: the CF time units carry a placeholder epoch (see jobs/simulate.py)
    with xr.open_dataset(outs["netcdf"] / "simulation.nc", decode_times=False) as ds:
        t = ds["time"].values
        names, cols = [], []
        for k, v in ds.data_vars.items():
            flat = v.values.reshape(v.shape[0], -1)
            names += [k.removeprefix("state:")] * flat.shape[1]
            cols += list(flat.T)
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.5) and t.size == 101
    assert header[0] == "time_s" and table.shape == (101, 1 + len(cols))
    np.testing.assert_array_equal(table[:, 0], t)
    np.testing.assert_array_equal(table[:, 1:], np.column_stack(cols))
    for h, n in zip(header[1:], names):
        assert h.startswith(n) or (n, h) == ("stick.spring", "stick_angle_rad")
    th = table[:, header.index("stick_angle_rad")]
    assert th[0] == pytest.approx(0.02) and np.ptp(th) > 1e-4   # --stick-angle0 default
    # a quaternion state is split into 4 columns whose norm stays 1
    q = table[:, [header.index(f"humerus.attitude_{c}") for c in "wxyz"]]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
