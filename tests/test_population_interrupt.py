"""Ctrl-C on `population`: the cluster stops in order (no SIGKILL, no traceback), one line names
the store a rerun continues from, no process is left behind, and the rerun finishes the job."""
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import psutil   # a dependency of dask.distributed
import pytest

from pilotbdft.analysis.population.envelopes import STATUS
from pilotbdft.cli import main
from pilotbdft.cli._common import interrupt_line
from pilotbdft.jobs import population as job

ROOT = Path(__file__).resolve().parents[1]
SIGINT_BIT = 1 << (signal.SIGINT - 1)   # its bit in /proc/<pid>/status SigBlk


def _blocked(status_text: str) -> bool:
    return bool(int(status_text.split("SigBlk:")[1].split()[0], 16) & SIGINT_BIT)


def _thread_mask() -> bool:
    return _blocked(Path(f"/proc/self/task/{threading.get_native_id()}/status").read_text())


def _child_mask() -> bool:
    """SIGINT blocked in a freshly spawned Python process (as Dask's Nanny starts workers)?"""
    code = "print(open('/proc/self/status').read())"
    return _blocked(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout)


@pytest.fixture
def plain_sigint():
    """SIGINT as a fresh interpreter has it (Python's default handler, not blocked), for
    the test's length: in the full suite an earlier test left it otherwise, and then the
    pending Ctrl-C was not raised."""
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    yield
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    signal.signal(signal.SIGINT, handler)


def test_threads_and_processes_started_in_the_block_do_not_see_ctrl_c(plain_sigint):
    seen = {}
    with pytest.raises(KeyboardInterrupt):   # the pending Ctrl-C is raised as the block ends
        with job._sigint_blocked():
            t = threading.Thread(target=lambda: seen.update(thread=_thread_mask()))
            t.start()
            t.join()
            seen["child"] = _child_mask()
            # to this thread (a signal to the process may go to any thread not blocking it)
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            seen["pending"] = signal.SIGINT in signal.sigpending()
    assert seen == {"thread": True, "child": True, "pending": True}
    assert not _thread_mask()   # the mask is restored


def test_local_cluster_workers_do_not_see_ctrl_c():
    with job._sigint_blocked():
        cluster, client = job._connect(None, 1)
    try:
        masks = client.run(lambda: Path("/proc/self/status").read_text())
        assert len(masks) == 1 and all(_blocked(m) for m in masks.values())
    finally:
        job._shutdown(client, cluster)
    assert cluster.status.name == "closed"


def test_interrupt_line_names_the_store_only_if_it_exists(tmp_path):
    store = tmp_path / "population.zarr"
    assert interrupt_line(store, what="pilot") == "interrupted; nothing was written"
    store.mkdir()
    line = interrupt_line(store, what="pilot")
    assert str(store) in line and "rerun the same command" in line


def test_ctrl_c_after_a_stored_pilot_exits_130_with_one_line(tmp_path, monkeypatch, capsys):
    """Inline (no Dask): Ctrl-C lands right after the first task is stored."""
    write = job._write

    def write_then_interrupt(path, res):
        write(path, res)
        raise KeyboardInterrupt

    monkeypatch.setattr(job, "_write", write_then_interrupt)
    out = tmp_path / "o"
    argv = ["population", "--n", "1", "--freqs", "2", "--a0", "0.05", "--scheduler", "inline",
            "--out", str(out)]
    assert main(argv) == 130
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln and "progress:" not in ln]
    store = out / "population.zarr"
    # the cost estimate before the work (1 pilot + the nominal one), then the one line
    assert len(err) == 2 and err[0].startswith(
        "pilotbdft: estimate: population --n 1 (1 setting, 1 frequency): 2 population task "
        "(fixed a0)s x "), err
    assert err[1:] == [f"pilotbdft: {interrupt_line(store, what='pilot')}"] and store.is_dir()
    done = job.open_population(store)
    assert (done["nominal_status"].values == STATUS["ok"]).sum() + (done["status"].values == STATUS["ok"]).sum() == 1
    monkeypatch.setattr(job, "_write", write)
    assert main(argv) == 0   # the rerun finishes the job
    done = job.open_population(store)
    assert (done["status"].values == STATUS["ok"]).all() and (done["nominal_status"].values == STATUS["ok"]).all()


def _descendants(pid) -> set:
    try:
        return {c.pid for c in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def _cmdline(pid) -> str:
    try:
        return " ".join(psutil.Process(pid).cmdline())[:200]
    except psutil.NoSuchProcess:
        return f"{pid} (gone)"


def _alive(pid) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.mark.slow   # a LocalCluster of 2 workers, twice: about a minute
def test_ctrl_c_of_the_terminal_stops_the_cluster_and_the_rerun_finishes(tmp_path):
    out = tmp_path / "o"
    argv = [sys.executable, "-m", "pilotbdft", "population", "--n", "3", "--freqs", "2",
            "--a0", "0.05", "--workers", "2", "--out", str(out)]
    env = dict(os.environ, PILOTBDFT_PROGRESS_SECONDS="0.2")
    # a session of its own: SIGINT to its group is what Ctrl-C in a terminal does
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    kids, total, before = set(), None, []
    try:
        for line in proc.stderr:   # wait for the first stored task, then press Ctrl-C
            before.append(line)
            kids |= _descendants(proc.pid)
            m = re.search(r"(\d+)/(\d+) task", line)
            if m and int(m.group(1)) >= 1:
                total = int(m.group(2))
                break
        assert total is not None, "the run ended before a task finished"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130   # not -9: no watchdog SIGKILL
    # the cost estimate came first: 3 pilots + the nominal one, on the 2 workers
    est = [ln for ln in before if "estimate:" in ln]
    assert len(est) == 1 and est[0].startswith(
        "pilotbdft: estimate: population --n 3 (1 setting, 1 frequency): 4 population task "
        "(fixed a0)s x "), before[:3]
    assert " / 2 workers = about " in est[0]
    assert "Traceback" not in stdout + rest and "Error" not in stdout + rest
    lines = [ln for ln in rest.splitlines()   # but progress and a worker's compile notice
             if ln and not re.match(r"pilotbdft: (progress|compiling) ", ln)]
    store = out / "population.zarr"
    assert lines == [f"pilotbdft: interrupted; every finished pilot is kept in {store}; "
                     "rerun the same command to continue"]
    assert store.is_dir()
    alive = [k for k in kids if _alive(k)]
    assert kids and not alive, [_cmdline(k) for k in alive]   # workers, tracker, watchdog: all gone
    again = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    left = {int(n) for n in re.findall(r"\d+/(\d+) task", again.stderr)}
    assert left and max(left) < total   # it continued: the stored tasks were not redone
    done = job.open_population(store)
    assert (done["status"].values == STATUS["ok"]).all() and (done["nominal_status"].values == STATUS["ok"]).all()
    assert np.isfinite(done["gain"].values).all()
