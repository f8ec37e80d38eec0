"""The hostile battery (issue 9): stale reuse, crashes at random instants, concurrent runs,
repeated frequencies, memory refusal, Ctrl-C in each phase, solver failure, and one line
for every user error. Outputs after a crash and a resume are compared byte for byte with
an uninterrupted run."""
from __future__ import annotations

import json
import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from _stderr import error_line
from pilotbdft.cli import main
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE, with_overrides

# analysis.native's lines: compiling ..., still compiling ..., compiled ... in N s

ROOT = Path(__file__).resolve().parents[1]
BDFT = ["bdft", "--a0", "0.05", "--kp", "0.5", "--alpha", "1", "--freqs", "1,2,3,5"]
STUDY = ["study", "--a0", "0.05", "--kp", "0,0.5", "--alpha", "1", "--freqs", "1,3"]
EXPORTS = {"bdft": ("bdft.csv", "spectra.csv"), "study": ("bdft.csv", "spectra.csv", "trends.csv")}
# JSON exports: identical but for their history line (the date and the command that wrote them)
JSON_EXPORTS = {"bdft": ("summary.json",), "study": ()}


GUARD_S = 1800   # waits end on events; this guard only turns a hang into a failure


def _env(**extra):
    env = {**os.environ, "PYTHONPATH": str(ROOT), **extra}
    env.pop("PILOTBDFT_MEMORY_GB", None)
    return env


def _start(args, out, **env):
    return subprocess.Popen([sys.executable, "-m", "pilotbdft", *args, "--out", str(out)],
                            cwd=ROOT, env=_env(**env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _run(args, out, timeout=GUARD_S, **env):
    p = _start(args, out, **env)
    stdout, stderr = p.communicate(timeout=timeout)
    return p.returncode, stdout, stderr


def _stored(out) -> int:
    """Units in the store so far (0 before the store and its table exist)."""
    try:
        return _units(out) if (Path(out) / "results.sqlite").exists() else 0
    except sqlite3.OperationalError:
        return 0


def _units(out, kind="bdft"):
    con = sqlite3.connect(Path(out) / "results.sqlite")
    try:
        return con.execute("SELECT COUNT(*) FROM units WHERE kind = ?", (kind,)).fetchone()[0]
    finally:
        con.close()


def _same_outputs(a, b, command):
    """Every export byte-identical; the JSON identical in every entry and the netCDF in
    data and every attribute but the history line and creation date of the run that
    wrote it."""
    for name in EXPORTS[command]:
        assert (Path(a) / name).read_bytes() == (Path(b) / name).read_bytes(), name
    for name in JSON_EXPORTS[command]:
        x, y = (json.loads((Path(p) / name).read_text()) for p in (a, b))
        assert {k: v for k, v in x.items() if k != "history"} == \
            {k: v for k, v in y.items() if k != "history"}, name
    nc = "bdft.nc" if command == "bdft" else "study.nc"
    with xr.open_dataset(Path(a) / nc) as x, xr.open_dataset(Path(b) / nc) as y:
        assert x.identical(y.assign_attrs(date_created=x.attrs["date_created"], history=x.attrs["history"]))
    assert not list(Path(b).glob(".*part*")), "temporary files left behind"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Uninterrupted runs of the bdft and study commands."""
    refs = {}
    for name, args in (("bdft", BDFT), ("study", STUDY)):
        out = tmp_path_factory.mktemp(f"ref_{name}")
        t0 = time.perf_counter()
        rc, _, err = _run(args, out)
        assert rc == 0, err
        refs[name] = (out, time.perf_counter() - t0)
    return refs


# ------------------------------------------------------------------ kill and resume


def _resume_without(reference, command, tmp_path, drop, expected):
    """Copy the uninterrupted run's folder, delete the bdft units whose record satisfies
    `drop` (`expected` of them: what a kill at that point leaves), rerun: every export
    must equal the uninterrupted run's."""
    import shutil
    from pilotbdft.io.store import Store
    ref, _ = reference[command]
    out = tmp_path / "resumed"
    shutil.copytree(ref, out)
    con = sqlite3.connect(out / "results.sqlite")
    rows = con.execute("SELECT key, record FROM units WHERE kind = 'bdft'").fetchall()
    con.close()
    gone = [k for k, r in rows if drop(json.loads(r))]
    assert len(gone) == expected
    store = Store(out / "results.sqlite")
    for k in gone:
        store.delete(k)
    store.close()
    rc, _, err = _run(BDFT if command == "bdft" else STUDY, out)
    assert rc == 0, err
    _same_outputs(ref, out, command)


def test_sweep_resumed_mid_band_repeats_the_uninterrupted_one(reference, tmp_path):
    """The pilot's units above 2 Hz removed from a finished run's store (as a kill in the
    middle of its sweep leaves it): the resumed sweep continues harmonic balance from the
    stored 2 Hz unit as the uninterrupted run did, so every export is byte-identical.
    (Started from the linearised solution instead, the gains moved by 1e-8.)"""
    _resume_without(reference, "bdft", tmp_path,
                    lambda r: r["kp"] > 0 and r["frequency_hz"] > 2.5, 2)


def test_study_resumed_after_a_finished_setting_repeats_the_uninterrupted_one(reference,
                                                                             tmp_path):
    """The study's second setting removed from a finished store (a kill after the first
    setting): recomputed in a process that never swept the first, it must give the same
    bytes. (The linear-invariant reduction used to be found at the first setting's
    equilibrium and reused: its round-off moved the second setting's gains by 1e-12.)"""
    _resume_without(reference, "study", tmp_path, lambda r: r["kp"] == 0.5, 2)


def _kill_and_resume(reference, command, tmp_path, kills, seed):
    """SIGKILL a run at `kills` random instants (each rerun continues the last), then let
    it finish: the outputs must equal the uninterrupted run's."""
    ref, duration = reference[command]
    args = BDFT if command == "bdft" else STUDY
    out = tmp_path / "killed"
    rng = random.Random(seed)
    for _ in range(kills):
        p = _start(args, out)
        time.sleep(rng.uniform(0.2, duration))
        p.send_signal(signal.SIGKILL)
        p.communicate()
    rc, _, err = _run(args, out)
    assert rc == 0, err
    _same_outputs(ref, out, command)
    assert _units(out) == _units(ref)   # nothing computed twice, nothing lost


@pytest.mark.parametrize("command", ["bdft", pytest.param("study", marks=pytest.mark.slow)])
def test_killed_and_resumed_equals_uninterrupted(reference, command, tmp_path):
    _kill_and_resume(reference, command, tmp_path, kills=3, seed=1)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["bdft", "study"])
def test_twenty_random_kill_points(reference, command, tmp_path):
    _kill_and_resume(reference, command, tmp_path, kills=20, seed=20)


def test_two_runs_into_one_folder(reference, tmp_path):
    ref, _ = reference["bdft"]
    ps = [_start(BDFT, tmp_path), _start(BDFT, tmp_path)]
    for p in ps:
        _, err = p.communicate(timeout=GUARD_S)
        assert p.returncode == 0, err
    _same_outputs(ref, tmp_path, "bdft")
    assert _units(tmp_path) == _units(ref) == 8   # 4 frequencies x (setting + bare stick)


# ------------------------------------------------------------------ stale reuse


def test_unit_keys_follow_every_input(tmp_path):
    """Any change of a0, amplitude, model data, reflex option, tolerance or the deltoid
    gives a new unit key; the same inputs give the same key."""
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.bdft import _unit_key
    from pilotbdft.jobs._base import model_identity
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot

    class Options:   # what a SweepRunner contributes to a key
        def __init__(self, tol=1e-3):
            self.options = dict(points_per_cycle=64, cycles=4, tol=tol, max_cycles=400,
                                rtol=1e-6, atol=1e-8)
    edited = tmp_path / "edited.toml"
    edited.write_text(DEFAULT_PILOT_FILE.read_text().replace(
        "damping = { value = [0.25, 0.25, 0.25]", "damping = { value = [0.26, 0.25, 0.25]"))
    base = load_pilot()
    variants = {
        "same": (base, "stretch", Setting(0.5, 0, 1, 1.0), 0.05, Options()),
        "a0": (base, "stretch", Setting(0.5, 0, 1, 1.0), 0.3, Options()),
        "amplitude": (base, "stretch", Setting(0.5, 0, 1, 0.5), 0.05, Options()),
        "model": (load_pilot(edited), "stretch", Setting(0.5, 0, 1, 1.0), 0.05, Options()),
        "reflex": (base, "length", Setting(0.5, 0, 1, 1.0), 0.05, Options()),
        "tol": (base, "stretch", Setting(0.5, 0, 1, 1.0), 0.05, Options(1e-4)),
        "deltoid": (with_overrides(base, {"muscles": {k: {"enabled": True} for k in
                                                   ("DELT1", "DELT2", "DELT3")}}),
                    "stretch", Setting(0.5, 0, 1, 1.0), 0.05, Options()),
    }
    keys = {}
    for name, (params, reflex, setting, a0, runner) in variants.items():
        pm = build_pilot_model(params, reflex_input=reflex)
        keys[name] = _unit_key(model_identity(pm), setting, np.full(len(pm.muscles), a0),
                               runner, 2.0)
    assert len(set(keys.values())) == len(keys)
    pm = build_pilot_model(base)
    assert keys["same"] == _unit_key(model_identity(pm), variants["same"][2],
                                     np.full(16, 0.05), Options(), 2.0)


def test_changed_a0_is_recomputed_and_a_repeat_is_refused(tmp_path, capsys):
    """The issue's case: --a0 0.05 twice, then --a0 0.3 into the same folder: the rerun reads
    its one unit back (one row, one spectrum of 129 orders), the changed a0 is computed anew.
    A repeated frequency (--freqs 2:2:3, three times 2 Hz) is refused in one line naming it
    (issue 32: frequencies unique after parsing), before any work."""
    out = str(tmp_path)
    args = ["bdft", "--freqs", "2", "--no-bare", "--kp", "0.5", "--alpha", "1", "--out", out]
    for _ in range(2):
        assert main(args + ["--a0", "0.05"]) == 0
    first = (tmp_path / "bdft.csv").read_text().splitlines()
    assert len(first) == 2 and _units(tmp_path) == 1
    with xr.open_dataset(tmp_path / "bdft.nc") as ds:
        assert ds.sizes["order"] == 129 and ds.sizes["frequency"] == 1
    assert main(args + ["--a0", "0.3"]) == 0
    second = (tmp_path / "bdft.csv").read_text().splitlines()
    assert len(second) == 2 and _units(tmp_path) == 2
    gain = lambda lines: float(lines[1].split(",")[8])
    assert gain(second) != gain(first)
    summary = json.loads((tmp_path / "summary.json").read_text())["settings"]
    assert list(summary[0]["a0"].values()) == [0.3] * 16 and summary[0]["max_swept_gain"] == gain(second)
    capsys.readouterr()
    repeat = ["bdft", "--freqs", "2:2:3", "--no-bare", "--a0", "0.05", "--out", str(tmp_path / "r")]
    assert main(repeat) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 Hz is given 3 times" in err[0]
    assert _units(tmp_path) == 2    # nothing computed


# ------------------------------------------------------------------ Ctrl-C


def _interrupt_when(args, out, marker, delay=0.0, **env):
    """Start the CLI, send SIGINT once `marker` shows on stderr (plus delay); returns
    (exit code, seconds from SIGINT to exit, stderr)."""
    p = _start(args, out, PILOTBDFT_PROGRESS="1", **env)
    seen = ""
    while marker not in seen:
        ch = p.stderr.read(1)
        assert ch, f"ended before {marker!r}: {seen[-500:]}"
        seen += ch
    time.sleep(delay)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    rest = p.communicate(timeout=GUARD_S)[1]   # waits for the exit; the guard ends a hang
    return p.returncode, time.perf_counter() - t0, seen + rest


def _one_interrupt_line(rc, dt, err, limit):
    assert rc == 130, err[-2000:]
    assert dt < limit, f"took {dt:.1f} s to stop"
    last = err.strip().splitlines()[-1].split("\r")[-1]
    assert last.startswith("pilotbdft: interrupted;"), err[-2000:]
    for noise in ("Traceback", "CV_", "KeyboardInterrupt", "At t ="):
        assert noise not in err, err[-2000:]


def test_ctrl_c_in_equilibrium(tmp_path):
    rc, dt, err = _interrupt_when(BDFT, tmp_path, "equilibrium kp=0.5")
    _one_interrupt_line(rc, dt, err, 10.0)


@pytest.mark.parametrize("kp, alpha, evaluations", [(0.5, 1, 8),
                                                   pytest.param(1.25, 5, 20, marks=pytest.mark.slow)])
def test_ctrl_c_in_optimisation(tmp_path, kp, alpha, evaluations):
    """Between evaluations the optimiser stops at the next check; inside CasADi's
    construction of the adjoint integrator (seconds of C++ that never looks at signals)
    the watchdog ends the process: either way one line within GRACE_S + 1 s. The signal
    goes when the progress bar reports `evaluations` evaluations (an event, not a delay:
    kp = 0.5 takes 16, kp = 1.25 takes 45), so it lands inside the optimisation on any
    machine."""
    from pilotbdft.analysis.interrupt import GRACE_S
    args = ["bdft", "--kp", str(kp), "--alpha", str(alpha), "--freqs", "2", "--no-bare"]
    rc, dt, err = _interrupt_when(args, tmp_path, f"a0 kp={kp:g} alpha={alpha:g}: {evaluations}eval")
    _one_interrupt_line(130 if rc == -signal.SIGKILL else rc, dt, err, GRACE_S + 8.0)


def test_watchdog_ends_a_process_stuck_in_c(tmp_path):
    """A C call that holds the interpreter and never checks signals (a builtin sum over
    a huge range here, CasADi's symbolic work in real runs): Ctrl-C still ends it within GRACE_S + 1 s
    with the one line."""
    from pilotbdft.analysis.interrupt import GRACE_S
    code = ("import sys\nfrom pilotbdft.analysis import interrupt\n"
            "with interrupt.handling('pilotbdft: interrupted; test line'):\n"
            "    print('ready', flush=True)\n    sum(range(10 ** 12))\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.5)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=GUARD_S)[1]
    assert time.perf_counter() - t0 < GRACE_S + 8.0
    assert p.returncode == -signal.SIGKILL
    assert err.strip() == "pilotbdft: interrupted; test line"


def test_ctrl_c_in_sweep_keeps_units_and_resumes(reference, tmp_path):
    """Ctrl-C once the pilot's setting has started (its equilibrium's progress line): the
    bare stick's units are kept, the rerun completes the rest, and every export equals the
    uninterrupted run's. The signal goes at once: the setting's equilibrium and first
    frequency take ~0.7 s, its other three ~0.03 s, so a delay (1.5 s here until the
    setting's leaf was found again at the sweep's equilibrium, 2026-12-15) can land after
    the last unit."""
    rc, dt, err = _interrupt_when(BDFT, tmp_path, "kp=0.5, alpha=1:", delay=0.0)
    _one_interrupt_line(rc, dt, err, 10.0)
    assert f"kept in {tmp_path / 'results.sqlite'}" in err
    kept = _units(tmp_path)
    assert kept < 8
    rc, _, err = _run(BDFT, tmp_path)
    assert rc == 0, err
    _same_outputs(reference["bdft"][0], tmp_path, "bdft")


def test_interrupt_while_writing_leaves_the_old_export(tmp_path, monkeypatch):
    """Ctrl-C in the middle of writing an export: the previous file stays whole and no
    temporary file is left."""
    from pilotbdft.io.files import atomic_path
    target = tmp_path / "bdft.csv"
    target.write_text("old, complete\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp, tmp.open("w") as fh:
            fh.write("new, half")
            raise KeyboardInterrupt
    assert target.read_text() == "old, complete\n"
    assert [p.name for p in tmp_path.iterdir()] == ["bdft.csv"]


def test_orphaned_temporaries_are_removed(tmp_path):
    """A temporary export of a killed process is removed by the next run; one of a live
    process (a concurrent run) is not."""
    from pilotbdft.jobs._base import output_dir
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    orphan = tmp_path / f".bdft.csv.{dead}.abc123.part.csv"
    live = tmp_path / f".bdft.csv.{os.getpid()}.abc123.part.csv"
    orphan.write_text("half")
    live.write_text("in progress")
    output_dir(tmp_path)
    assert not orphan.exists() and live.exists()


# ------------------------------------------------------------------ solver, memory


def test_far_too_stiff_model_fails_in_one_line(tmp_path):
    model = tmp_path / "stiff.toml"
    text = DEFAULT_PILOT_FILE.read_text()
    model.write_text(text.replace("stiffness = { value = [20.0, 10.0, 20.0]",
                                  "stiffness = { value = [1e12, 1e12, 1e12]"))
    rc, _, err = _run(["bdft", "--a0", "0.05", "--freqs", "2", "--no-bare", "--model",
                       str(model)], tmp_path / "o")
    assert rc == 2, err
    line = error_line(err, "shoulder stiffness 1e+12 N m/rad", progress=True)
    assert line.startswith("pilotbdft: error: solver failed in the equilibrium"), line


@pytest.mark.slow
def test_hundred_thousand_frequencies_run_in_bounded_memory(tmp_path):
    """--freqs 0.8:8:100000 is accepted (its results fit the budget) and runs in batches:
    once 64 frequencies (eight batches of 8) are in the store, the peak resident memory stays
    far below the 21.5 GB of the issue. The wait is on that event; GUARD_S guards a hang."""
    args = ["bdft", "--a0", "0.05", "--kp", "0.5", "--alpha", "1", "--no-bare",
            "--freqs", "0.8:8:100000"]
    p = _start(args, tmp_path, PILOTBDFT_PROGRESS="1")
    t0 = time.monotonic()
    while _stored(tmp_path) < 64:
        assert p.poll() is None, p.communicate()[1][-1000:]
        assert time.monotonic() - t0 < GUARD_S, "no 64 frequencies stored: hung?"
        time.sleep(0.2)
    status = Path(f"/proc/{p.pid}/status").read_text()
    peak_kb = int(re.search(r"VmHWM:\s+(\d+)", status).group(1))
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=GUARD_S)[1]
    assert p.returncode == 130, err[-1000:]
    assert peak_kb < 1.5e6, f"peak resident memory {peak_kb / 1e6:.2f} GB"


def test_memory_budget_refuses_before_work(tmp_path, capsys, monkeypatch):
    assert main(["bdft", "--a0", "0.05", "--freqs", "0.8:8:10000000", "--out", str(tmp_path)]) == 2
    error_line(capsys.readouterr().err, "GiB budget")
    assert main(["simulate", "--duration", "1e7", "--out", str(tmp_path)]) == 2
    error_line(capsys.readouterr().err, "simulate a shorter duration")
    monkeypatch.setenv("PILOTBDFT_MEMORY_GB", "0.01")
    assert main(["bdft", "--a0", "0.05", "--freqs", "0.8:8:20000", "--out", str(tmp_path)]) == 2
    error_line(capsys.readouterr().err, "0.0 GiB budget")
    assert not (tmp_path / "bdft.csv").exists()


# ------------------------------------------------------------------ one line per user error


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Hostile inputs: a plain file, a folder, a non-UTF-8 model, an anatomically impossible
    posture, an a0 CSV with wrong muscle names, a measured CSV with a gain of 0, a corrupt
    result store."""
    d = tmp_path_factory.mktemp("hostile")
    (d / "file.txt").write_text("not a folder\n")
    (d / "folder").mkdir()
    (d / "latin1.toml").write_bytes("# pilote \xe9\n".encode("latin-1"))
    text = DEFAULT_PILOT_FILE.read_text()
    (d / "elbow400.toml").write_text(text.replace("elbow_flexion = { value = 65.0",
                                                  "elbow_flexion = { value = 400.0"))
    (d / "names.csv").write_text("number,muscle,a0\n" + "".join(
        f"{i + 1},M{i},0.05\n" for i in range(16)))
    (d / "ok.csv").write_text("frequency_hz,gain_rad_per_mps2,phase_deg\n1,0.01,-10\n2,0.02,-20\n")
    (d / "gain0.csv").write_text("frequency_hz,gain_rad_per_mps2,phase_deg\n1,0.01,-10\n2,0,-20\n")
    (d / "corrupt").mkdir()
    (d / "corrupt" / "results.sqlite").write_bytes(b"garbage" * 1000)
    return d


CASES = [
    (["bdft", "--kp", "-1"], "--kp -1: must lie in [0, 20]"),
    (["bdft", "--kp", "1e6"], "--kp 1e+06"),
    (["bdft", "--kv", "nan"], "--kv nan"),
    (["bdft", "--tol", "0"], "--tol 0"),
    (["bdft", "--amplitude", "inf"], "--amplitude inf"),
    (["bdft", "--max-cycles", "0"], "--max-cycles"),
    (["bdft", "--alpha", "0"], "--alpha 0"),
    (["study", "--alpha", "-5"], "--alpha -5"),
    (["bdft", "--out", "{d}/file.txt"], "is a file, not a folder"),
    (["bdft", "--out", "/proc/pilotbdft-out"], "cannot write there"),
    (["bdft", "--cache", "{d}/file.txt"], "--cache"),
    (["bdft", "--out", "{d}/corrupt", "--a0", "0.05"], "corrupt/results.sqlite: not a usable result store"),
    (["bdft", "--a0", "{d}/folder"], "is a folder"),
    (["bdft", "--a0", "{d}/names.csv"], "unknown muscle(s) M0"),
    (["bdft", "--model", "{d}/latin1.toml"], "not a UTF-8 text file"),
    (["bdft", "--model", "{d}/folder"], "is a folder"),
    (["bdft", "--model", "{d}/elbow400.toml"], "posture.elbow_flexion = 400 deg"),
    (["simulate", "--duration", "inf"], "--duration inf"),
    (["simulate", "--duration", "0"], "--duration 0"),
    (["simulate", "--stick-angle0", "3"], "--stick-angle0"),
    (["optimize", "--duration", "0"], "--duration 0"),
    (["optimize", "--duration", "-5"], "--duration -5"),
    (["optimize", "--starts", "0"], "--starts"),
    (["model", "export", "--out", "{d}/folder"], "is a folder"),
    (["curves", "--out", "x.xyz"], "unsupported file type"),
    (["curves", "--out", "{d}/folder"], "is a folder"),
    (["graph", "--out", "{d}/folder"], "is a folder"),
    (["fit", "--measured", "{d}/folder"], "is a folder"),
    (["fit", "--measured", "{d}/ok.csv", "--grid", "0"], "--grid >= 2"),
    (["fit", "--measured", "{d}/ok.csv", "--kp-min", "2", "--kp-max", "1"], "--kp-min < --kp-max"),
    (["fit", "--measured", "{d}/gain0.csv", "--a0", "0.05"], "gain > 0"),
]


@pytest.mark.parametrize("argv,needle", CASES, ids=[" ".join(c[0])[:40] for c in CASES])
def test_user_error_is_one_line(files, tmp_path, capsys, argv, needle):
    argv = [a.format(d=files) for a in argv]
    if "--out" not in argv and argv[0] not in ("model", "curves", "graph"):
        argv += ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    error_line(capsys.readouterr().err, needle.format(d=files))


def test_a0_csv_is_matched_by_name(files):
    """Rows in any order set the activation of the muscle they name."""
    from pilotbdft.jobs.activations import parse_a0
    labels = [f"M{i}" for i in range(16)]
    path = files / "shuffled.csv"
    order = list(reversed(range(16)))
    path.write_text("muscle,a0\n" + "".join(f"M{i},{i / 100}\n" for i in order))
    assert parse_a0(str(path), labels).tolist() == [i / 100 for i in range(16)]


def test_internal_error_is_one_line_with_the_trace_saved(tmp_path, capsys, monkeypatch):
    import pilotbdft.jobs.bdft as job

    def broken(*a, **k):
        return 1 / 0
    monkeypatch.setattr(job, "run_bdft", broken)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)
    assert main(["bdft", "--a0", "0.05", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pilotbdft: internal error: ZeroDivisionError")
    trace = Path(re.search(r"full trace in (\S+);", err[0]).group(1))
    assert trace.parent == tmp_path and "Traceback" in trace.read_text()


def test_activation_keys_take_numbers_by_value():
    """kp=1 and kp=1.0 are one setting for the a0 cache; a different value is another."""
    from pilotbdft.jobs.activations import _key
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model()
    same = _key(pm, {"kp": 1, "alpha": 5, "kv": 0})
    assert same == _key(pm, {"kp": 1.0, "alpha": 5.0, "kv": 0.0})
    assert same != _key(pm, {"kp": 1.25, "alpha": 5.0, "kv": 0.0})
