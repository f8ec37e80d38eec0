"""Progress anywhere (issue 29): with stderr redirected to a file, as from a script or a
notebook, the main job prints plain progress lines (stage, units done/total, elapsed)
within seconds; on a terminal tqdm is kept."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time

from pilotbdft.cli._common import LineProgress, progress

LINE = re.compile(r"^pilotbdft: progress: .+: \d+(/\d+)? \w+.*, \d+ s")


def test_bdft_with_stderr_to_a_file_prints_progress_lines(tmp_path):
    log = tmp_path / "log"
    env = {k: v for k, v in os.environ.items() if k != "PILOTBDFT_PROGRESS"}
    # On a warm cache the job ends in ~1.5 s, under the default 5 s interval, and a short
    # run prints nothing by design; with the shortest interval (0.1 s) and a sweep of 40
    # frequencies (~0.5 s on an idle 2-core machine) the sweep spans several heartbeats.
    env["PILOTBDFT_PROGRESS_SECONDS"] = "0.1"
    start = time.monotonic()
    with log.open("w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "pilotbdft", "bdft", "--a0", "0.05",
                                 "--freqs", "0.5:10:40", "--no-bare", "--out", str(tmp_path / "X")],
                                stdout=subprocess.DEVNULL, stderr=err, env=env)
        first = None
        while proc.poll() is None and first is None:
            if any(LINE.match(line) for line in log.read_text().splitlines()):
                first = time.monotonic() - start
            time.sleep(0.2)
        assert proc.wait(timeout=600) == 0, log.read_text()[-2000:]
    lines = [line for line in log.read_text().splitlines() if LINE.match(line)]
    assert lines, log.read_text()[-2000:]
    if first is not None:   # seen while running: within 10 s of the start
        assert first < 10.0, f"first progress line after {first:.1f} s"


def test_line_progress_is_chosen_off_a_terminal_and_rate_limited(monkeypatch, capsys):
    monkeypatch.delenv("PILOTBDFT_PROGRESS", raising=False)
    monkeypatch.setenv("PILOTBDFT_PROGRESS_SECONDS", "0.3")
    LineProgress.start_run()
    with progress(4, "demo stage", "freq") as bar:
        assert isinstance(bar, LineProgress)
        for _ in range(4):
            time.sleep(0.25)
            bar.update(1)
    err = capsys.readouterr().err.splitlines()
    assert err and all(LINE.match(line) for line in err), err
    assert len(err) <= 5, err                          # about one line per 0.3 s, not per update
    assert err[-1].startswith("pilotbdft: progress: demo stage: 4/4 freq") and "(done)" in err[-1]


def test_a_short_run_prints_nothing(monkeypatch, capsys):
    monkeypatch.delenv("PILOTBDFT_PROGRESS", raising=False)
    LineProgress.start_run()
    with progress(2, "quick", "freq") as bar:
        bar.update(2)
    assert capsys.readouterr().err == ""


def test_progress_off(monkeypatch):
    monkeypatch.setenv("PILOTBDFT_PROGRESS", "0")
    assert not isinstance(progress(1, "x"), LineProgress)
