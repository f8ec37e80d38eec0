"""Issue 32: a fuzzer of the command line. Hypothesis draws a command and option values
from that command's own option table (its argparse parser: every option of every command
is a candidate), valid ones and hostile ones (out of range, NaN, inf, empty, huge, wrong
type, repeated), and input files mutated from valid ones (truncated, binary junk, a value
of the wrong type, a line deleted so a key is missing, a wrong schema version). Every
draw must end in exit 0, or exit 2 with one line on stderr, never "internal error".

It exercises the validation stage: the jobs (`pilotbdft.jobs.*` entry points the commands
call) are replaced by a stub that ends the command as soon as it is reached, so a draw
that passes every check costs what the checks cost (reading and building the model, well
under a second), not a sweep. Commands that do their work in the CLI itself (model
show/export/scale, muscles, graph, curves) run in full. The fast subset (60 draws) runs in
the default suite; the slow one (2000 draws) under the slow marker.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pilotbdft.cli import build_parser, main
from pilotbdft.pilot.params import DEFAULT_PILOT_FILE

# the job entry points the commands call: reaching one means every check has passed
JOBS = {"bdft": ["run_bdft"], "claims": ["run_claims"], "compile": ["compile_native"],
        "fit": ["run_fit"], "linear_bdft": ["run_linear_bdft"], "linearize": ["run_linearize"],
        "population": ["population_job"], "reproduce": ["run_reproduce"],
        "rpc": ["run_rpc", "rpc_map"], "rpc_describing": ["rpc_describing"],
        "rpc_population": ["rpc_population"], "sensitivity": ["run_sensitivity"],
        "simulate": ["run_simulation"], "study": ["run_study"],
        "activations": ["cached_activations"]}

# besides, every function of a jobs module named like an entry point (a newer command's
# job is stubbed without an entry here)
ENTRY = re.compile(r"^(run_\w+|\w+_job|rpc_\w+)$")

FILE_OPTIONS = {"--model", "--vehicle", "--measured", "--a0"}
HOSTILE = ["", " ", "nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e-320",
           "99999999999999999999", "abc", "1,,2", "1,1", "1,2,1.0", "0.8:8:0", "1:1:3",
           "8:0.8:3", "0.8:8:-2", "0.8:8:3", "1e9:1e10:2", ",", "0x10", "[]", "null",
           "0.5", "1", "2", "5"]


# plausible values of the options that have neither a default nor choices
PLAUSIBLE = {"--stature": ["1.8", "1.6"], "--mass": ["80", "60"], "--sex": ["m", "f"],
             "--population": ["3"], "--n": ["3"], "--readings": ["default"],
             "--amplitudes": ["0.5,1"], "--gearing": ["1,1.1"], "--kp": ["0.5", "0,0.5"],
             "--alpha": ["1", "1,5"], "--a0": ["0.05"], "--duration": ["0.1"]}


# options drawn in every command line of a command (its main input, even if optional)
ALWAYS = {"fit": ("--measured",)}


class ReachedWork(BaseException):
    """Raised by the job stubs: the command's checks all passed."""


def _stub(*args, **kwargs):
    raise ReachedWork


def _commands():
    """(argv prefix, parser) of every command, from the CLI's own parser."""
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        inner = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if inner:
            for action, p in inner[0].choices.items():
                yield [name, action], p
        else:
            yield [name], parser


COMMANDS = list(_commands())


def make_inputs(d):
    """Valid input files to mutate, in folder `d`: the pilot data file, its JSON export, a
    measured BDFT, the example vehicle and an a0 CSV and JSON; returns (d, texts)."""
    from pilotbdft.io import load_model
    from pilotbdft.io.model_json import export_model
    from pilotbdft.vehicle import example_vehicle_path
    labels = [m.label for m in load_model().enabled_muscles]
    files = {
        "model.toml": DEFAULT_PILOT_FILE.read_text(),
        "model.json": json.dumps(export_model(load_model()), indent=1),
        "measured.csv": "frequency_hz,gain_rad_per_mps2,phase_deg\n1,0.01,-10\n2,0.02,-20\n"
                        "4,0.015,-60\n",
        "vehicle.toml": example_vehicle_path().read_text(),
        "a0.csv": "muscle,a0\n" + "".join(f"{m},0.05\n" for m in labels),
        "a0.json": json.dumps({"labels": labels, "a0": [0.05] * len(labels)}),
    }
    for name, text in files.items():
        (d / name).write_text(text)
    return d, files


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("fuzz-inputs"))


def _mutate(text: str, kind: str, where: float, junk: bytes) -> bytes:
    """`text` changed by one mutation; `where` in [0, 1) picks the place."""
    data = text.encode()
    at = int(where * len(data))
    lines = text.splitlines(keepends=True)
    if kind == "truncate":
        return data[:at]
    if kind == "junk":
        return junk
    if kind == "junk_inside":
        return data[:at] + junk + data[at:]
    if kind == "drop_line":
        i = int(where * len(lines))
        return "".join(lines[:i] + lines[i + 1:]).encode()
    if kind == "wrong_type":
        import re
        # numbers that are values (after "= ", ": ", "[", ", " or a CSV comma), not the
        # digits inside a source string or a comment
        numbers = list(re.finditer(r"(?:(?<== )|(?<=: )|(?<=\[)|(?<=, )|(?<=,)|(?<=^))"
                                   r"-?\d+(\.\d+)?(e-?\d+)?(?![\w.])", text, re.M))
        if not numbers:
            return data
        m = numbers[int(where * len(numbers))]
        return (text[:m.start()] + ['"x"', "[]", "{}", "true", "-1e999", "1e999", "nan", "0",
                                    "-1", "1e300", "[1, 2]", "x"][at % 12]
                + text[m.end():]).encode()
    if kind == "schema":
        return (text.replace('"schema_version": 1', '"schema_version": 99')
                .replace('kind = "', 'kind = "x').replace("frequency_hz", "freq")).encode()
    return data


mutations = st.sampled_from(["none", "truncate", "junk", "junk_inside", "drop_line",
                             "wrong_type", "schema"])


@st.composite
def file_value(draw, inputs, option):
    d, files = inputs
    base = {"--model": ["model.toml", "model.json"], "--vehicle": ["vehicle.toml"],
            "--measured": ["measured.csv"], "--a0": ["a0.csv", "a0.json"]}[option]
    name = draw(st.sampled_from(base))
    kind = draw(mutations)
    if kind == "none":
        return str(d / name)
    data = _mutate(files[name], kind, draw(st.floats(0, 0.999)),
                   draw(st.binary(min_size=1, max_size=64)))
    out = d / "mutated" / f"{draw(st.integers(0, 10 ** 9))}{Path(name).suffix}"
    out.parent.mkdir(exist_ok=True)
    out.write_bytes(data)
    return str(out)


@st.composite
def option_value(draw, inputs, action, folder):
    """A value for `action`: often a plausible one (its default, one of its choices, a
    valid file), so that the later checks are reached too; else a hostile one."""
    opt = action.option_strings[0]
    if opt in FILE_OPTIONS and draw(st.booleans()):
        return draw(file_value(inputs, opt))
    if opt in ("--out", "--cache", "--export"):
        return draw(st.sampled_from([str(folder / "out")] * 4 + [
            str(folder / "out" / "x.nc"), str(inputs[0] / "model.toml"),
            str(inputs[0] / "model.toml" / "sub"), str(inputs[0]), str(folder / "o.json"),
            str(folder / "o.toml"), ""]))
    plausible = [str(c) for c in action.choices or ()] + PLAUSIBLE.get(opt, [])
    if action.default not in (None, False) and not isinstance(action.default, list):
        plausible.append(str(action.default))
    if action.type is int:
        plausible += ["1", "2", "3"]
    hostile = st.sampled_from(HOSTILE + (["0", "-5", str(10 ** 6)] if action.type is int else []))
    if plausible and draw(st.integers(0, 2)):
        return draw(st.sampled_from(plausible))
    return draw(hostile | st.floats(allow_nan=True, allow_infinity=True).map(repr)
                | st.text(max_size=8))


@st.composite
def command_line(draw, inputs, folder, names=None):
    """argv: a command, a few of its options with drawn values, its required options."""
    prefix, parser = draw(st.sampled_from([c for c in COMMANDS if names is None or c[0][0] in names]))
    actions = [a for a in parser._actions if a.option_strings and a.dest != "help"]
    chosen = draw(st.lists(st.sampled_from(actions), max_size=4, unique_by=lambda a: a.dest))
    chosen += [a for a in actions if (a.required or a.option_strings[0] in ALWAYS.get(prefix[0], ()))
               and a not in chosen]
    argv = list(prefix)
    for action in chosen:
        if action.nargs == 0:
            argv.append(action.option_strings[0])
        else:
            # --opt=value: a value such as -1 is not taken for an option
            argv.append(f"{action.option_strings[0]}={draw(option_value(inputs, action, folder))}")
    if not any(a.dest == "out" for a in chosen) and any(a.dest == "out" for a in actions):
        argv += ["--out", str(folder / "out" / ("f.png" if prefix == ["curves"] else
                                                "f.toml" if prefix == ["model", "scale"] else
                                                "f.dot" if prefix == ["graph"] else
                                                "f.json" if prefix == ["model", "export"] else "o"))]
    return argv


def _entry_points():
    """(module, name) of every job entry point: JOBS, and the functions of each
    pilotbdft.jobs module whose names match ENTRY."""
    import inspect
    import pkgutil
    import pilotbdft.jobs
    found = {(importlib.import_module(f"pilotbdft.jobs.{m}"), n) for m, names in JOBS.items()
             for n in names}
    for info in pkgutil.iter_modules(pilotbdft.jobs.__path__):
        mod = importlib.import_module(f"pilotbdft.jobs.{info.name}")
        found |= {(mod, n) for n, v in vars(mod).items() if ENTRY.match(n)
                  and inspect.isfunction(v) and v.__module__ == mod.__name__}
    return sorted(found, key=lambda t: (t[0].__name__, t[1]))


@contextlib.contextmanager
def _validation_only(folder):
    """Jobs stubbed, progress off, working folder `folder`; all restored afterwards."""
    saved, cwd = [], os.getcwd()
    for mod, name in _entry_points():
        saved.append((mod, name, getattr(mod, name)))
        setattr(mod, name, _stub)
    env = os.environ.get("PILOTBDFT_PROGRESS")
    os.environ["PILOTBDFT_PROGRESS"] = "0"
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(cwd)
        for mod, name, fn in saved:
            setattr(mod, name, fn)
        os.environ.pop("PILOTBDFT_PROGRESS", None) if env is None else \
            os.environ.__setitem__("PILOTBDFT_PROGRESS", env)


def run(argv):
    """(outcome, exit code, stderr) of one command line run in-process; outcome 'work'
    (a job was reached: every check passed), 'done' (exit 0), 'refused' (exit 2, one
    line) or 'BAD' (anything else: an internal error, a traceback, several lines)."""
    import warnings
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")   # a warning is a line on a user's stderr,
        for hidden in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                       ResourceWarning):   # except those Python hides by default
            warnings.filterwarnings("ignore", category=hidden)
        try:
            code = main(argv)
        except ReachedWork:
            code = "work"
        except SystemExit as exc:   # argparse: a mistyped command line
            code = exc.code
    text = err.getvalue() + "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)
    lines = text.strip().splitlines()
    if "internal error" in text or "Traceback" in text:
        return "BAD", code, text
    if code == "work":
        return "work", code, text
    if code == 0:
        return "done", code, text
    if code == 2 and len(lines) == 1 and "error: " in lines[0]:
        return "refused", code, text
    return "BAD", code, text


def _fuzz(inputs, folder, names=None):
    seen = {"work": 0, "done": 0, "refused": 0}

    @given(argv=command_line(inputs, folder, names))
    def draw(argv):
        outcome, code, err = run(argv)
        assert outcome != "BAD", (argv, code, err)
        seen[outcome] += 1
    return draw, seen


FAST = settings(max_examples=60, deadline=None, database=None, derandomize=True,
                suppress_health_check=list(HealthCheck))
SLOW = settings(max_examples=2000, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


def test_fuzz_command_line_fast(inputs, tmp_path_factory):
    """60 draws (fixed seed) over every command; none is an internal error."""
    folder = tmp_path_factory.mktemp("fuzz-run")
    draw, seen = _fuzz(inputs, folder)
    with _validation_only(folder):
        FAST(draw)()
    assert seen["refused"] > 0 and sum(seen.values()) >= 60


@pytest.mark.slow
def test_fuzz_command_line_long(inputs, tmp_path_factory):
    """2000 draws over every command (a new seed each run)."""
    folder = tmp_path_factory.mktemp("fuzz-run")
    draw, seen = _fuzz(inputs, folder)
    with _validation_only(folder):
        SLOW(draw)()
    print(f"fuzz outcomes: {seen}")
    assert sum(seen.values()) >= 2000


def test_stubs_name_real_entry_points():
    """Every stubbed job exists, so a renamed job cannot make the fuzzer run real work."""
    for module, names in JOBS.items():
        mod = importlib.import_module(f"pilotbdft.jobs.{module}")
        for name in names:
            assert callable(getattr(mod, name)), f"pilotbdft.jobs.{module}.{name}"
