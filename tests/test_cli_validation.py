"""Issue 32: every bad input of the newer commands ends in one line on stderr and exit 2,
naming the input and its allowed range, before any work (one test per case of the issue),
and the ranges are those of their sources (MoBL-ARMS 4.1 read again from the .osim file;
the YXY shoulder angles checked by rebuilding the rotation)."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from _stderr import error_line
from pilotbdft.cli import main
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE

# analysis.native's lines: compiling ..., still compiling ..., compiled ... in N s

OSIM = Path(__file__).resolve().parent / "data" / "opensim" / "MOBL_ARMS_41.osim"


@pytest.fixture(autouse=True)
def _quiet(monkeypatch):
    monkeypatch.setenv("PILOTBDFT_PROGRESS", "0")


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    """The hostile files of the issue's cases."""
    d = tmp_path_factory.mktemp("bad")
    (d / "list.json").write_text("[]")
    (d / "null.json").write_text("null")
    (d / "afile").write_text("a file, not a folder\n")
    (d / "folder").mkdir()
    (d / "binary.toml").write_bytes(bytes(range(256)) * 3)
    head = "frequency_hz,gain_rad_per_mps2,phase_deg\n"
    (d / "ok.csv").write_text(head + "1,0.01,-10\n2,0.02,-20\n3,0.02,-30\n")
    (d / "repeat.csv").write_text(head + "1,0.01,-10\n1.0,0.02,-20\n3,0.02,-30\n")
    text = DEFAULT_PILOT_FILE.read_text()
    for name, old, new in (("adduction179.toml", "shoulder_adduction = { value = 5.0",
                            "shoulder_adduction = { value = 179.0"),
                           ("stick50m.toml", 'length = { value = 0.5, unit = "m"',
                            'length = { value = 50.0, unit = "m"')):
        assert text.count(old) == 1
        (d / name).write_text(text.replace(old, new))
    (d / "a0_repeat.csv").write_text("muscle,a0\nPECM2,0.05\nLAT1,0.05\nPECM2,0.1\n")
    return d


def _refused(capsys, argv, *needles):
    """main(argv) exits 2 with exactly one stderr line that holds every needle, besides
    the native compiler's notes of a check that needs the model's code (the first test
    on a worker with an empty cache compiles it)."""
    assert main([str(a) for a in argv]) == 2
    return error_line(capsys.readouterr().err, *needles)


# ---------------------------------------------------------------- internal errors on bad input

@pytest.mark.parametrize("name,kind", [("list.json", "list"), ("null.json", "null")])
def test_model_show_json_that_is_not_an_object(d, capsys, name, kind):
    _refused(capsys, ["model", "show", "--model", d / name], f"--model {d / name}",
             f"expected a JSON object (a table of keys), got a {kind}")


@pytest.mark.parametrize("command", [["fit", "--measured", "{d}/ok.csv"], ["sensitivity"]])
def test_out_an_existing_file(d, capsys, command):
    argv = [a.format(d=d) for a in command] + ["--out", d / "afile"]
    _refused(capsys, argv, f"--out {d / 'afile'}: is a file, not a folder")


@pytest.mark.parametrize("command", [["fit", "--measured", "{d}/ok.csv"], ["sensitivity"]])
def test_out_below_a_file(d, capsys, command):
    argv = [a.format(d=d) for a in command] + ["--out", d / "afile" / "sub"]
    _refused(capsys, argv, f"--out {d / 'afile' / 'sub'}: cannot write there")
    assert (d / "afile").is_file()


def test_rpc_binary_vehicle(d, capsys, tmp_path):
    _refused(capsys, ["rpc", "--vehicle", d / "binary.toml", "--out", tmp_path],
             f"--vehicle {d / 'binary.toml'}", "not a UTF-8 text file")


def test_model_scale_out_an_existing_folder(d, capsys):
    _refused(capsys, ["model", "scale", "--stature", "1.8", "--mass", "80", "--sex", "m",
                      "--out", d / "folder"], f"--out {d / 'folder'}: is a folder")
    assert not list(d.glob("folder*.tmp"))


def test_model_scale_out_of_an_unknown_kind(d, capsys, tmp_path):
    _refused(capsys, ["model", "scale", "--stature", "1.8", "--mass", "80", "--sex", "m",
                      "--out", tmp_path / "pilot.txt"], "unsupported file type '.txt'", ".toml")


@pytest.mark.parametrize("stature", [1.45, 1.9, 2.2, 2.45])
def test_model_scale_writes_only_files_that_model_accepts(stature, capsys, tmp_path):
    """Brute force over statures from the survey's range to past it: `model scale` writes a
    file exactly when `--model` (its range checks) accepts that pilot, and refuses in one
    line otherwise; the written file is then read and checked again on its own."""
    from pilotbdft.cli._common import UserError
    from pilotbdft.cli._inputs import check_model
    from pilotbdft.pilot.params import load_pilot
    from pilotbdft.pilot.scaling import Subject, scale_pilot
    try:
        check_model(scale_pilot(Subject(stature, 80.0, "m")).params)
        accepted = True
    except UserError:
        accepted = False
    out = tmp_path / "p.toml"
    code = main(["model", "scale", "--stature", str(stature), "--mass", "80", "--sex", "m",
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert (code == 0) == accepted == out.exists(), (stature, code, err)
    if accepted:
        check_model(load_pilot(out))
    else:
        assert len(err) == 1 and f"--stature {stature:g}" in err[0] and "outside" in err[0]


def test_fit_repeated_frequency(d, capsys, tmp_path):
    _refused(capsys, ["fit", "--measured", d / "repeat.csv", "--out", tmp_path],
             f"--measured {d / 'repeat.csv'}", "line 3 repeats the frequency 1.0 of line 2")


@pytest.mark.parametrize("value", ["0", "-3"])
def test_fit_max_evaluations_below_one(d, capsys, tmp_path, value):
    _refused(capsys, ["fit", "--measured", d / "ok.csv", "--max-evaluations", value,
                      "--out", tmp_path], f"--max-evaluations {value}: must lie in [1, 100000]")


def test_fit_amplitude_zero(d, capsys, tmp_path):
    _refused(capsys, ["fit", "--measured", d / "ok.csv", "--amplitude", "0", "--out", tmp_path],
             "--amplitude 0: must lie in (0, 100]", "m/s^2")


@pytest.mark.parametrize("option,value", [("--gain-sigma", "nan"), ("--phase-sigma", "nan"),
                                          ("--gain-sigma", "inf"), ("--phase-sigma", "-1")])
def test_fit_sigma_not_a_positive_finite_number(d, capsys, tmp_path, option, value):
    _refused(capsys, ["fit", "--measured", d / "ok.csv", option, value, "--out", tmp_path],
             f"{option} {value}: must lie in (0, ")


def test_fit_bounds_not_finite(d, capsys, tmp_path):
    _refused(capsys, ["fit", "--measured", d / "ok.csv", "--alpha-max", "inf", "--out", tmp_path],
             "--alpha-max inf: must lie in (0, 100]")


# ---------------------------------------------------------------- nonsense accepted without a word

@pytest.mark.parametrize("order", ["0", "-1", "1000"])
def test_linearize_balanced_order_outside_one_to_n(capsys, tmp_path, order):
    _refused(capsys, ["linearize", "--a0", "0.05", "--reduce", "balanced", "--order", order,
                      "--out", tmp_path], f"--order {order}: must lie in 1..")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("max_hz", ["0", "-2", "nan"])
def test_linearize_modal_max_hz_not_positive(capsys, tmp_path, max_hz):
    _refused(capsys, ["linearize", "--a0", "0.05", "--reduce", "modal", "--max-hz", max_hz,
                      "--out", tmp_path], f"--max-hz {max_hz}: must lie in (0, ")


def test_linearize_modal_max_hz_that_keeps_no_state(capsys, tmp_path):
    """A cut below the slowest mode would write a 0-state model: refused, nothing left."""
    _refused(capsys, ["linearize", "--a0", "0.05", "--reduce", "modal", "--max-hz", "0.001",
                      "--out", tmp_path], "--max-hz 0.001: keeps no mode", "nothing written")
    assert not list(tmp_path.glob("pilot.*")) and not (tmp_path / "linearize.json").exists()


def test_linearize_order_without_balanced(capsys, tmp_path):
    _refused(capsys, ["linearize", "--a0", "0.05", "--order", "4", "--out", tmp_path],
             "--order belongs to --reduce balanced")


@pytest.mark.parametrize("top", ["0", "-1"])
def test_sensitivity_top_below_one(capsys, tmp_path, top):
    _refused(capsys, ["sensitivity", "--top", top, "--out", tmp_path], f"--top {top}: must be >= 1")


def test_model_with_shoulder_adduction_179(d, capsys):
    line = _refused(capsys, ["model", "show", "--model", d / "adduction179.toml"],
                    "shoulder_adduction 179", "outside the joint range", "MoBL-ARMS 4.1")
    assert "MOBL_ARMS_41.osim" in line


def test_model_with_a_50_m_stick(d, capsys):
    _refused(capsys, ["model", "show", "--model", d / "stick50m.toml"],
             "stick.length 50 m, outside 0.2 to 1 m")


@pytest.mark.parametrize("command", [["bdft"], ["study"], ["simulate"]])
def test_no_muscles_with_a0(capsys, tmp_path, command):
    _refused(capsys, command + ["--no-muscles", "--a0", "0.05", "--out", tmp_path],
             "--a0 0.05: not with --no-muscles")


def test_a0_file_with_a_repeated_muscle(d, capsys, tmp_path):
    _refused(capsys, ["bdft", "--a0", d / "a0_repeat.csv", "--out", tmp_path],
             f"--a0 {d / 'a0_repeat.csv'}: line 4 repeats the muscle PECM2 of line 2")


@pytest.mark.parametrize("command", [["bdft"], ["sensitivity"]])
def test_repeated_frequency_after_parsing(capsys, tmp_path, command):
    """1 and 1.0 are one frequency, and so are 1 and 1 + 1e-12 (the sweep keys its units
    to 9 decimals, so it would merge them); so are the points of 2:2:3."""
    _refused(capsys, command + ["--freqs", "1,2,1.0", "--out", tmp_path],
             "--freqs: frequency 1 Hz is given 2 times")
    _refused(capsys, command + ["--freqs", "1,1.000000000001", "--out", tmp_path],
             "--freqs: frequency 1 Hz is given 2 times")
    _refused(capsys, command + ["--freqs", "2:2:3", "--out", tmp_path],
             "--freqs: frequency 2 Hz is given 3 times")


def test_refused_run_leaves_no_folder(capsys, tmp_path):
    out = tmp_path / "new" / "deeper"
    _refused(capsys, ["sensitivity", "--top", "0", "--out", out], "--top 0")
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------- the ranges and their sources

def test_joint_ranges_are_those_of_the_osim_file():
    """MOBL_RANGES_DEG against <Coordinate><range> of MoBL-ARMS 4.1, read here again."""
    from pilotbdft.cli._inputs import MOBL_RANGES_DEG
    ranges = {c.get("name"): [math.degrees(float(v)) for v in c.find("range").text.split()]
              for c in ET.parse(OSIM).iter("Coordinate")}
    for name, (lo, hi) in MOBL_RANGES_DEG.items():
        assert ranges[name] == pytest.approx([lo, hi], abs=1e-6), name


def _R(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    i, j = [(1, 2), (2, 0), (0, 1)]["xyz".index(axis)]
    R = np.eye(3)
    R[i, i] = R[j, j] = c
    R[i, j], R[j, i] = -s, s
    return R


def test_shoulder_angles_rebuild_the_rotation():
    """mobl_coordinates inverts R = Ry(e) Rx(-s) Ry(r), checked by rebuilding R from its
    answer over random orientations (a second construction, not the decomposition)."""
    from pilotbdft.cli._inputs import mobl_coordinates
    rng = np.random.default_rng(7)
    for _ in range(200):
        e, s, r = rng.uniform(-180, 180), rng.uniform(1, 179), rng.uniform(-180, 180)
        R = _R("y", e) @ _R("x", -s) @ _R("y", r)
        c = mobl_coordinates(R)
        rebuilt = _R("y", c["elv_angle"]) @ _R("x", -c["shoulder_elv"]) @ _R("y", c["shoulder_rot"])
        assert np.allclose(rebuilt, R, atol=1e-9)
        assert c["shoulder_elv"] == pytest.approx(s)


def test_pure_movements_give_the_mobl_meaning():
    """Abduction is elevation in the frontal plane (elv_angle 0), flexion in the sagittal
    plane (elv_angle 90), the model's R_h convention (Rx(adduction) Rz(flexion) Ry(rot))."""
    from pilotbdft.cli._inputs import mobl_coordinates
    flex = mobl_coordinates(_R("z", 40))
    assert flex["elv_angle"] == pytest.approx(90) and flex["shoulder_elv"] == pytest.approx(40)
    abd = mobl_coordinates(_R("x", -40))   # negative adduction = abduction
    assert abd["elv_angle"] == pytest.approx(0) and abd["shoulder_elv"] == pytest.approx(40)
    assert mobl_coordinates(np.eye(3))["elv_angle"] is None   # hanging arm: undefined


@pytest.mark.parametrize("model", [None, OSIM, OSIM.with_name("MOBL_ARMS_41_Scaled.osim")])
def test_shipped_models_lie_within_the_ranges(model):
    from pilotbdft.cli._inputs import check_model
    from pilotbdft.io import load_model
    check_model(load_model(model))


def test_segment_ranges_hold_the_survey_extremes():
    """The de Leva joint-centre lengths at the ANSUR II shortest woman and tallest man lie
    inside the segment ranges (pilot-anthropometry.md sections 1 and 3.1)."""
    from pilotbdft.cli._inputs import SEGMENT_RANGES_M
    upper, fore = SEGMENT_RANGES_M.values()
    for (lo, hi), f, m in ((upper, 275.1 / 1735, 281.7 / 1741), (fore, 264.3 / 1735, 268.9 / 1741)):
        assert lo < 1.409 * f < 1.993 * m < hi
        assert lo < 1.741 * m < hi and lo < 1.735 * f < hi   # de Leva's own reference subjects


def test_a0_json_naming_a_muscle_twice(capsys, tmp_path):
    path = tmp_path / "a0.json"
    path.write_text('{"PECM2": 0.05, "LAT1": 0.05, "PECM2": 0.1}')
    _refused(capsys, ["bdft", "--a0", path, "--out", tmp_path / "o"],
             f"--a0 {path}: muscle PECM2 is given 2 times")
    path.write_text('{"labels": ["PECM2", "PECM2"], "a0": [0.05, 0.1]}')
    _refused(capsys, ["bdft", "--a0", path, "--out", tmp_path / "o"], "muscle PECM2 is given 2 times")


# ---------------------------------------------------------------- cost estimate before long work

class _Reached(BaseException):
    """The job was called: every check, the estimate included, has passed."""


def _stub(*args, **kwargs):
    raise _Reached


def test_fit_grid_past_the_budget_is_refused_before_work(d, capsys, tmp_path, monkeypatch):
    """--grid 100: 10000 start points at the measured cost of one evaluation is hours."""
    import pilotbdft.jobs.fit as job
    from pilotbdft.cli._cost import BUDGET_S, UNIT_COST_S
    monkeypatch.setattr(job, "run_fit", _stub)
    cost = UNIT_COST_S["fit evaluation (linear forward)"][0]
    assert (100 ** 2 + 60) * cost > BUDGET_S > (4 ** 2 + 60) * cost
    line = _refused(capsys, ["fit", "--measured", d / "ok.csv", "--grid", "100", "--out", tmp_path],
                    "fit --grid 100: about", "10060 fit evaluation (linear forward)s",
                    "past the budget of 30 min", "--yes")
    assert "estimate" not in line
    with pytest.raises(_Reached):   # --yes: the same command goes ahead
        main(["fit", "--measured", str(d / "ok.csv"), "--grid", "100", "--yes", "--out", str(tmp_path)])


def test_estimate_line_counts_every_task(tmp_path, capsys, monkeypatch):
    """Two tasks, --grid 3, --max-evaluations 5: 2 x (9 + 5) = 28 evaluations announced."""
    import pilotbdft.jobs.fit as job
    monkeypatch.setattr(job, "run_fit", _stub)
    monkeypatch.delenv("PILOTBDFT_PROGRESS")
    csv = tmp_path / "two.csv"
    csv.write_text("frequency_hz,gain_rad_per_mps2,phase_deg,task\n1,0.01,-10,A\n2,0.02,-20,A\n"
                   "1,0.01,-10,B\n2,0.02,-20,B\n")
    with pytest.raises(_Reached):
        main(["fit", "--measured", str(csv), "--grid", "3", "--max-evaluations", "5",
              "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "estimate: fit --grid 3: 28 fit evaluation (linear forward)s" in err


def test_claims_announces_its_readings(tmp_path, capsys, monkeypatch):
    import pilotbdft.jobs.claims as job
    monkeypatch.setattr(job, "run_claims", _stub)
    monkeypatch.delenv("PILOTBDFT_PROGRESS")
    with pytest.raises(_Reached):
        main(["claims", "--readings", "default;deltoid=True", "--out", str(tmp_path)])
    assert "estimate: claims (2 readings): 2 claims readings" in capsys.readouterr().err


def test_rpc_population_past_the_budget_is_refused_before_work(capsys, tmp_path, monkeypatch):
    import pilotbdft.jobs.rpc_population as job
    monkeypatch.setattr(job, "rpc_population", _stub)
    _refused(capsys, ["rpc", "--population", "5000", "--a0", "0.05", "--out", tmp_path],
             "rpc --population 5000: about", "5000 rpc population pilots", "--yes")
    with pytest.raises(_Reached):
        main(["rpc", "--population", "5000", "--a0", "0.05", "--yes", "--out", str(tmp_path)])


def test_population_past_the_budget_is_refused_before_work(capsys, tmp_path, monkeypatch):
    """--n 2000 with a0 optimised per pilot: 2001 tasks at the measured task cost, on
    at most 2 workers, is hours; --yes goes ahead, and nothing is written before."""
    import pilotbdft.jobs.population as job
    from pilotbdft.cli._cost import BUDGET_S, UNIT_COST_S
    monkeypatch.setattr(job, "population_job", _stub)
    assert 2001 * UNIT_COST_S["population task (a0 optimised)"][0] / 2 > BUDGET_S
    out = tmp_path / "o"
    _refused(capsys, ["population", "--n", "2000", "--workers", "2", "--out", out],
             "population --n 2000 (1 setting, 12 frequencies): about",
             "2001 population task (a0 optimised)s", "/ 2 workers", "--yes")
    assert not out.exists()
    with pytest.raises(_Reached):
        main(["population", "--n", "2000", "--workers", "2", "--yes", "--out", str(out)])


def test_population_estimate_counts_tasks_frequencies_and_workers(capsys, tmp_path, monkeypatch):
    """3 pilots and the nominal one at 2 settings: 8 tasks; with fixed a0 a task is the
    measured sweep scaled from its 12 frequencies to 3; inline, one at a time."""
    import pilotbdft.jobs.population as job
    from pilotbdft.cli._cost import UNIT_COST_S
    monkeypatch.setattr(job, "population_job", _stub)
    monkeypatch.delenv("PILOTBDFT_PROGRESS")
    with pytest.raises(_Reached):
        main(["population", "--n", "3", "--kp", "0.5,1", "--freqs", "1,2,4", "--a0", "0.05",
              "--scheduler", "inline", "--out", str(tmp_path / "o")])
    sweep = UNIT_COST_S["population task (fixed a0)"][0] * 3 / 12
    err = capsys.readouterr().err
    assert (f"estimate: population --n 3 (2 settings, 3 frequencies): 8 population task "
            f"(fixed a0)s x {sweep:.3g} s = about {8 * sweep:.0f} s") in err, err


# ---------------------------------------------------------------- found by the fuzzer's mutations

@pytest.mark.parametrize("old,new,needle", [
    ("[parameters]\n", "parameters = 5\n[other]\n", "[parameters]: must be a table"),
    ("Y_v = { value = -0.037880", 'Y_v = { value = "x"', "'Y_v' value must be a finite number"),
    ("Y_v = { value = -0.037880", "Y_v = { value = [1, 2]", "'Y_v' value must be a finite number"),
    ("Y_v = { value = -0.037880", "Y_v = { value = nan", "got nan"),
    ("Y_v = { value = -0.037880", "Y_v = { value = -inf", "got -inf")])
def test_vehicle_values_of_the_wrong_kind(capsys, tmp_path, old, new, needle):
    from pilotbdft.vehicle import example_vehicle_path
    text = example_vehicle_path().read_text()
    assert text.count(old) == 1
    path = tmp_path / "vehicle.toml"
    path.write_text(text.replace(old, new))
    _refused(capsys, ["rpc", "--vehicle", path, "--a0", "0.05", "--out", tmp_path / "o"],
             "--vehicle: vehicle.toml", needle)


def test_muscle_point_far_outside_the_arm(capsys, tmp_path):
    """An insertion 1e300 m away overflowed the model build (an internal error)."""
    text = DEFAULT_PILOT_FILE.read_text()
    old = "value = [0.03956, -0.28978, 0.05316]"
    assert text.count(old) == 1
    path = tmp_path / "far.toml"
    path.write_text(text.replace(old, "value = [1e300, -0.28978, 0.05316]"))
    _refused(capsys, ["model", "show", "--model", path], "ECR insertion has a coordinate of",
             "beyond 1.5 m")


@pytest.mark.parametrize("value,shown", [("5", "5"), ("1e308", "1e+308"), ("inf", "inf")])
def test_population_spread_beyond_two_sigma(capsys, tmp_path, value, shown):
    """The 2000-draw fuzz run met an exp overflow in the sampling at --kp-cv 1e308."""
    _refused(capsys, ["rpc", "--population", "3", "--kp-cv", value, "--a0", "0.05",
                      "--out", tmp_path], f"--kp-cv {shown}: must lie in [0, 2]")


def test_model_file_named_once(capsys):
    line = _refused(capsys, ["model", "show", "--model", "nan"], "model file nan: unknown model format")
    assert line.count("nan") == 1


@pytest.mark.parametrize("option", ["--model", "--out"])
def test_empty_path(capsys, option):
    """--out '' would have written into the working folder; --model '' read as a folder."""
    _refused(capsys, ["sensitivity", option, ""], f"{option}: empty; give a")
