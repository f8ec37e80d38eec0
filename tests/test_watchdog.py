"""Issue 32, "no process outlives a command": the watchdog process that `main()` starts
(`analysis.interrupt.handling`, which ends a process stuck in a long C++ call after
Ctrl-C) is ended and reaped before `main()` returns -- on success, on a refused input, on
an internal error and on Ctrl-C -- and no ResourceWarning ("subprocess N is still
running") is raised.

The reference is the kernel's list of this process's children (/proc/<pid>/task/*/children,
which lists a child until it is reaped, zombies included): the children after main()
must be those before it. Each stubbed command also looks at that list while it runs, so
the check is shown to see the watchdog (a check that never saw it would pass vacuously).
"""
from __future__ import annotations

import gc
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

import pilotbdft.cli.muscles as muscles_cli
from pilotbdft.cli import main

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path(f"/proc/self/task").is_dir(), reason="needs /proc")


def _children() -> set:
    """PIDs of this process's children not yet reaped (any thread's)."""
    pids = set()
    for f in Path("/proc/self/task").glob("*/children"):
        try:
            pids |= {int(p) for p in f.read_text().split()}
        except OSError:   # a thread that ended meanwhile
            pass
    return pids


def _watchdogs(pids) -> set:
    """The PIDs among `pids` that run the watchdog (its code is given with -c)."""
    found = set()
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"-c" in cmd.split(b"\0") and b"os.kill(pid, signal.SIGKILL)" in cmd:
            found.add(pid)
    return found


def _run(argv, monkeypatch, tmp_path, body=None):
    """main(argv) with the `muscles` command replaced by `body` (if given); returns the
    exit code, the watchdogs seen while the command ran, the children left and the
    ResourceWarnings raised (garbage collected before the count)."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))   # an internal error's trace file
    monkeypatch.setenv("PILOTBDFT_PROGRESS", "0")
    seen = set()
    if body is not None:
        def run(args):
            # the child's /proc entry can lag its start under load: look again for a while
            # (a guard against a hang, not a deadline the check depends on)
            for _ in range(100):
                seen.update(_watchdogs(_children()))
                if seen:
                    break
                time.sleep(0.05)
            return body(args)
        monkeypatch.setattr(muscles_cli, "run", run)
    before = _children()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        code = main(argv)
        gc.collect()
    left = _children() - before
    return code, seen, left, [w for w in caught if issubclass(w.category, ResourceWarning)]


def _ok(args):
    return 0


def _user_error(args):
    from pilotbdft.cli._common import UserError
    raise UserError("--demo: refused")


def _internal_error(args):
    raise RuntimeError("a bug")


def _ctrl_c(args):
    # a real SIGINT: the handler raises KeyboardInterrupt and the C-level handler wakes
    # the watchdog, which starts its GRACE_S countdown
    signal.raise_signal(signal.SIGINT)
    raise AssertionError("SIGINT did not interrupt")


@pytest.mark.parametrize("body, expected", [(_ok, 0), (_user_error, 2), (_internal_error, 1),
                                            (_ctrl_c, 130)],
                         ids=["success", "user-error", "internal-error", "ctrl-c"])
def test_no_watchdog_outlives_main(body, expected, monkeypatch, tmp_path):
    code, seen, left, resource = _run(["muscles"], monkeypatch, tmp_path, body)
    assert code == expected
    assert len(seen) == 1, "the command ran without a watchdog: the check would see nothing"
    assert not left, f"children left after main() returned: {sorted(left)}"
    assert not resource, [str(w.message) for w in resource]


def test_a_real_command_leaves_no_child(monkeypatch, tmp_path):
    """The `muscles` table in full (about a second): nothing left, no warning."""
    code, _, left, resource = _run(["muscles"], monkeypatch, tmp_path)
    assert code == 0 and not left and not resource


def test_no_resource_warning_under_w_error():
    """The issue's reproduction: `python -W error::ResourceWarning`, main() in-process;
    a warning there is an exception in Popen.__del__, printed as "Exception ignored"."""
    code = ("import sys\nfrom pilotbdft.cli import main\nrc = main(['muscles'])\n"
            "import gc\ngc.collect()\nsys.exit(rc)\n")
    done = subprocess.run([sys.executable, "-W", "error::ResourceWarning", "-c", code], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)   # a guard against hangs only
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ResourceWarning" not in done.stderr and "Exception ignored" not in done.stderr, \
        done.stderr[-2000:]
