"""Timing a whole command in a fresh process, for the benchmarks that time processes."""
from __future__ import annotations

import resource
import subprocess
import time


def children_cpu() -> float:
    """CPU seconds (user + system) of every finished child of this process so far."""
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run_timed(cmd, cwd, env, cpu=None) -> float:
    """Wall seconds of `cmd` run in `cwd` with the environment `env` (the whole of it);
    its CPU seconds are appended to the list `cpu`. A failure ends the benchmark with the
    command's last stderr: a timing of a failed run means nothing."""
    c0, t0 = children_cpu(), time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(children_cpu() - c0)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed:\n{done.stderr[-2000:]}")
    return wall


__all__ = ["children_cpu", "run_timed"]
