"""Native code for CasADi functions (analysis/native.py): the same numbers as CasADi's
virtual machine, a disk cache keyed by the function, and a quiet fallback."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis import native as nat
from pilotbdft.analysis import _compilers


def _fn(scale=1.0):
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    y = ca.vertcat(ca.sin(x[0]) * p[0], x[1] * x[2] + p[1] ** 2, scale * ca.exp(-x[2]))
    return ca.Function("toy_rates", [x, p], [y])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(tmp_path))
    for name, empty in (("_LOADED", {}), ("_PATHS", {}), ("_BUILDING", {}), ("_FAILED", set()),
                        ("_BESIDE", set())):
        monkeypatch.setattr(nat, name, empty)
    return tmp_path


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_native_equals_the_virtual_machine_and_is_cached(cache):
    f = _fn()
    g = nat.native(f)
    assert g is not f and g.class_name() == "External"
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, p = rng.standard_normal(3), rng.standard_normal(2)
        np.testing.assert_array_equal(np.array(g(x, p)), np.array(f(x, p)))
    libs = list((cache / "native").glob("toy_rates_*.so"))
    assert len(libs) == 1
    assert nat.native(f) is g                                  # loaded once per process
    other = nat.native(_fn(scale=2.0))                         # another function, another file
    assert len(list((cache / "native").glob("toy_rates_*.so"))) == 2
    assert float(other(np.zeros(3), np.zeros(2))[2]) == 2.0


def test_switched_off_or_without_a_compiler_it_is_the_function_itself(cache, monkeypatch):
    f = _fn()
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")
    assert nat.native(f) is f
    monkeypatch.delenv("PILOTBDFT_NATIVE")
    monkeypatch.setattr(nat, "_compiler", lambda: None)
    assert nat.native(f) is f


@pytest.mark.skipif(shutil.which("false") is None, reason="no 'false' command")
def test_a_failing_compiler_falls_back_with_a_warning(cache, monkeypatch, caplog):
    monkeypatch.setattr(nat, "_compiler", lambda: shutil.which("false"))
    f = _fn()
    with caplog.at_level("WARNING"):
        assert nat.native(f) is f
    assert "using CasADi's VM" in caplog.text
    assert not list((cache / "native").glob("*.so"))           # nothing half-written


def test_reduced_rates_through_a_full_function_equal_the_reduced_function():
    """ReducedEquations.through(full.function()) against function(): same rates; and
    jacobian_through(full Jacobian) against the Jacobian of the reduced rates."""
    from types import SimpleNamespace

    from pilotbdft.bondgraph.reduction import reduce_states
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    xdot = ca.vertcat(x[2], x[2], -30 * x[0] - 10 * ca.sin(x[1]) - p[0] * x[2] + u[0])
    f = ca.Function("ode", [t, x, u, p], [xdot])
    eq = SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot, nx=3, x0=np.zeros(3),
                         p_default=np.array([0.8]), function=lambda name="ode": f)
    red = reduce_states(eq)
    assert red.invariants.count == 1
    via = red.through(f)
    pr = red.parameters(np.array([0.8]), np.array([0.1, 0.3, 0.0]))
    rng = np.random.default_rng(2)
    full_jac = ca.Function("lin", [t, x, u, p], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    jac_via = red.jacobian_through(full_jac)
    jac_red = ca.Function("r", [red.t, red.x, red.u, red.p],
                          [ca.jacobian(red.xdot, red.x), ca.jacobian(red.xdot, red.u)])
    for _ in range(4):
        xr, uu = rng.standard_normal(red.nx), rng.standard_normal(1)
        np.testing.assert_allclose(np.array(via(0.0, xr, uu, pr)),
                                   np.array(red.function()(0.0, xr, uu, pr)), rtol=1e-13, atol=1e-13)
        for a, b in zip(jac_via(0.0, xr, uu, pr), jac_red(0.0, xr, uu, pr)):   # chain rule
            np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-13, atol=1e-13)


def _levels_started(monkeypatch):
    """A spy on the compiler runs: the optimisation level of each, in order."""
    started = []
    real_popen = nat.subprocess.Popen
    monkeypatch.setattr(nat.subprocess, "Popen", lambda cmd, *a, **k: started.extend(
        c for c in cmd if c.startswith("-O")) or real_popen(cmd, *a, **k))
    return started


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_a_large_source_compiles_quick_first_and_compiling_upgrades_it(cache, monkeypatch):
    """First need: compiled at once (no VM fallback), a large source at -O0; inside
    `compiling()`, rebuilt at -O1; a later process loads the -O1 file without compiling;
    a small source compiles at -O1 directly. Every library equals the VM's numbers."""
    started = _levels_started(monkeypatch)
    monkeypatch.setattr(nat, "LARGE_SOURCE_BYTES", 100)       # the toy's C counts as large
    f = _fn(scale=3.0)
    x, p = np.ones(3), np.ones(2)
    g = nat.native(f)
    assert g.class_name() == "External" and started == ["-O0"]
    path = nat.native_library("toy_lib", "later", lambda: [f])
    assert path is not None and started == ["-O0", "-O0"]
    with nat.compiling():                                      # as `pilotbdft compile` does
        g1 = nat.native(f)
        path1 = nat.native_library("toy_lib", "later", lambda: [f])
    assert started == ["-O0", "-O0", "-O1", "-O1"] and path1 != path
    for fn in (g, g1, ca.external("toy_rates", path), ca.external("toy_rates", path1)):
        np.testing.assert_array_equal(np.array(fn(x, p)), np.array(f(x, p)))
    monkeypatch.setattr(nat, "_PATHS", {})                     # as in a later process
    assert nat.native_library("toy_lib", "later", lambda: [f]) == path1 and len(started) == 4
    monkeypatch.setattr(nat, "LARGE_SOURCE_BYTES", 10 ** 9)
    nat.native(_fn(scale=4.0))
    assert started[-1] == "-O1" and len(started) == 5
    assert {p.name.rsplit("_", 1)[0] for p in nat.libraries()} == {"toy_rates", "toy_lib"}


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_a_library_of_several_functions_loads_each_by_name(cache, monkeypatch):
    """native_library: two functions in one file, each loaded by its name, equal to the VM;
    the next request finds the file (no rebuild); switched off, no library."""
    f, y = _fn(), ca.SX.sym("y", 2)
    g = ca.Function("toy_other", [y], [ca.vertcat(y[0] * y[1], ca.cos(y[1]))])
    built = []
    path = nat.native_library("toy_lib", "toy key", lambda: built.append(1) or [f, g])
    assert path is not None and built == [1]
    rng = np.random.default_rng(1)
    x, p, yv = rng.standard_normal(3), rng.standard_normal(2), rng.standard_normal(2)
    np.testing.assert_array_equal(np.array(ca.external("toy_rates", path)(x, p)), np.array(f(x, p)))
    np.testing.assert_array_equal(np.array(ca.external("toy_other", path)(yv)), np.array(g(yv)))
    monkeypatch.setattr(nat, "_PATHS", {})                     # as in a later process
    assert nat.native_library("toy_lib", "toy key", lambda: built.append(2) or [f, g]) == path
    assert built == [1]
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")
    assert nat.native_library("toy_lib", "other key", lambda: [f]) is None


def _two_functions():
    y = ca.SX.sym("y", 2)
    return [_fn(), ca.Function("toy_other", [y], [ca.vertcat(y[0] * y[1], ca.cos(y[1]))])]


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc (whether the killed compilers are gone)")
def test_a_library_compiles_its_functions_side_by_side_and_a_failure_stops_them_all(
        cache, tmp_path, monkeypatch, caplog):
    """Two functions in one library: a translation unit each, compiled at the same time
    (a wrapper logs the start and end of each `-c` run), then linked; each loads by name
    with the VM's numbers. When one unit fails, the other's compiler (and its child) is
    killed at once and the library falls back to the VM with a warning, no file left."""
    monkeypatch.setattr(nat.os, "cpu_count", lambda: 2)
    log = tmp_path / "runs"
    cc = tmp_path / "cc.sh"
    cc.write_text(f'#!/bin/sh\ncase "$*" in *" -c "*) echo start $(date +%s.%N) >> {log}; '
                  f'sleep 1;; esac\n{nat._compiler()} "$@"\nrc=$?\ncase "$*" in *" -c "*) '
                  f'echo end $(date +%s.%N) >> {log};; esac\nexit $rc\n')
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    f, g = _two_functions()
    path = nat.native_library("toy_pair", "two units", lambda: [f, g])
    events = [line.split() for line in log.read_text().splitlines()]
    starts = sorted(float(t) for kind, t in events if kind == "start")
    ends = sorted(float(t) for kind, t in events if kind == "end")
    assert len(starts) == len(ends) == 2 and starts[1] < ends[0]   # they overlapped
    x, p, yv = np.ones(3), np.ones(2), np.array([0.3, -1.2])
    np.testing.assert_array_equal(np.array(ca.external("toy_rates", path)(x, p)), np.array(f(x, p)))
    np.testing.assert_array_equal(np.array(ca.external("toy_other", path)(yv)), np.array(g(yv)))
    pids = tmp_path / "pids"             # now: unit 0 fails after 0.5 s, unit 1 would take 60 s
    bad = tmp_path / "bad_cc.sh"
    bad.write_text(f'#!/bin/sh\ncase "$*" in *_0.c*) sleep 0.5; exit 1;; esac\n'
                   f'sleep 60 &\necho $$ $! > {pids}\nwait\n')
    bad.chmod(0o755)
    monkeypatch.setenv("CC", str(bad))
    started = time.monotonic()
    with caplog.at_level("WARNING"):
        assert nat.native_library("toy_pair", "failing units", lambda: [f, g]) is None
    assert time.monotonic() - started < 30 and "using CasADi's VM" in caplog.text
    driver, child = _wait_for(pids)
    _wait_until(lambda: _gone(driver) and _gone(child), "the other unit's compiler killed")
    assert len(list((cache / "native").glob("toy_pair_*.so"))) == 1   # only the first library


_RACE = """
import casadi as ca
from pilotbdft.analysis import native
x = ca.SX.sym("x", 2)
f = ca.Function("toy_race", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[1]))])
print(native.native(f).class_name())
"""


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_processes_needing_one_library_compile_it_once(cache, tmp_path):
    """Three processes ask for the same new function at once: the lock file lets one
    compile while the others wait, then they load its file (the compiler ran once)."""
    log = tmp_path / "calls"
    cc = tmp_path / "cc.sh"      # the real compiler, counting its runs
    cc.write_text(f"#!/bin/sh\necho run >> {log}\nsleep 0.5\nexec {nat._compiler()} \"$@\"\n")
    cc.chmod(0o755)
    env = {**os.environ, "PILOTBDFT_CACHE_DIR": str(cache), "CC": str(cc)}
    procs = [subprocess.Popen([sys.executable, "-c", _RACE], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate(timeout=GUARD_S) for p in procs]   # waits for exit; the guard only ends a hang
    assert [o[0].strip() for o in outs] == ["External"] * 3, outs
    assert log.read_text().split() == ["run"]
    assert sum("compiling toy_race_" in o[1] for o in outs) == 1   # the one progress line


def _sleepy_compiler(tmp_path):
    """A stand-in compiler: a driver that starts a child (as gcc starts cc1), writes
    both pids and waits."""
    pids = tmp_path / "pids"
    cc = tmp_path / "slow_cc.sh"
    cc.write_text(f"#!/bin/sh\nsleep 60 &\necho $$ $! > {pids}\nwait\n")
    cc.chmod(0o755)
    return str(cc), pids


def _gone(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] == "Z"     # a zombie: ended, not yet reaped by init
    except FileNotFoundError:
        return True
    finally:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            pass


GUARD_S = 1800   # an overall guard that turns a hang into a failure, never a deadline


def _wait_until(condition, what):
    """Poll for an event (a file written, a process gone); the guard only ends a hang."""
    guard = time.time() + GUARD_S
    while not condition():
        assert time.time() < guard, f"never happened: {what}"
        time.sleep(0.02)


def _wait_for(path):
    _wait_until(lambda: path.exists() and len(path.read_text().split()) == 2, f"{path} written")
    return [int(v) for v in path.read_text().split()]


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_a_timeout_kills_the_compiler_and_its_children(tmp_path):
    """The compiler runs in a process group of its own: a timeout kills the driver and
    its child (gcc's cc1), not only the driver."""
    cc, pids = _sleepy_compiler(tmp_path)
    with pytest.raises(subprocess.TimeoutExpired):
        _compilers.run_compiler([cc], timeout=1.0)
    driver, child = _wait_for(pids)
    _wait_until(lambda: _gone(driver) and _gone(child), "compiler group killed")


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_ctrl_c_while_compiling_kills_the_compiler_group(tmp_path, monkeypatch):
    """A Ctrl-C recorded by `interrupt` (on any thread) ends the wait with
    KeyboardInterrupt, after the whole compiler group is killed."""
    from pilotbdft.analysis import interrupt
    cc, pids = _sleepy_compiler(tmp_path)
    monkeypatch.setattr(interrupt, "_event", threading.Event())
    # the Ctrl-C arrives once the compiler runs (its pid file is the event), not on a clock;
    # without the interrupt the wait would end by the compiler's own exit (60 s) or the
    # timeout, and no KeyboardInterrupt would be raised
    threading.Thread(target=lambda: (_wait_for(pids), interrupt._event.set()), daemon=True).start()
    with pytest.raises(KeyboardInterrupt):
        _compilers.run_compiler([cc], timeout=GUARD_S)
    driver, child = _wait_for(pids)
    _wait_until(lambda: _gone(driver) and _gone(child), "compiler group killed")


def _toy_pendulum():
    """A damped pendulum with a cost quadrature, as the equations free_integrator takes."""
    from types import SimpleNamespace
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 0), ca.SX.sym("p", 3)
    xdot = ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1])
    return SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot), ca.vertcat(x[0] ** 2, p[2] * x[1] ** 2)


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_native_integrator_equals_the_vm_one_and_its_gradient_the_differences(cache):
    """free_integrator(native=True): the oracle and the functions CVODES derives from it
    are compiled into one library on first need; every function CVODES calls (forward
    and adjoint) is then native, and J and
    its adjoint gradient equal the VM's to round-off; the gradient equals fourth-order
    central differences of J (h = 1e-2: truncation ~h^4 J^(5) / 30 ~ 1e-9; J's error at
    rtol 1e-10, over h, ~1e-8: 1e-6 of the largest component allows both)."""
    from pilotbdft.analysis.compiled import free_integrator
    eq, quad = _toy_pendulum()

    def cost(native):
        F = free_integrator(eq, np.array([0.0, 3.0]), 1e-10, 1e-12, quadrature=quad,
                            linear_solver="lapacklu", native=native)
        p = ca.MX.sym("p", 3)
        J = ca.sum1(F(x0=[0.8, 0.0], p=p)["qf"])
        return ca.Function("fg", [p], [J, ca.gradient(J, p)])
    vm = cost(False)
    assert "External" not in {f.class_name() for f in vm.find_functions()}
    fast = cost(True)
    assert list((cache / "native").glob("cvodes_dae_*.so"))
    kinds = {f.name(): f.class_name() for f in fast.find_functions()}
    for name in ("dae", "daeF", "jacF", "quadF", "daeB", "quadB", "adj1_dae"):
        assert kinds[name] == "External", name
    pv = np.array([9.81, 0.3, 0.5])
    (J0, g0), (J1, g1) = ([np.array(v).ravel() for v in fn(pv)] for fn in (vm, fast))
    np.testing.assert_allclose(J1, J0, rtol=1e-12)
    np.testing.assert_allclose(g1, g0, rtol=1e-12, atol=1e-14)
    h, scale = 1e-2, np.max(np.abs(g1))
    for k in range(3):    # fourth-order central differences
        e = np.zeros(3)
        e[k] = h
        Jk = [float(fast(pv + s * e)[0]) for s in (2, 1, -1, -2)]
        fd = (-Jk[0] + 8 * Jk[1] - 8 * Jk[2] + Jk[3]) / (12 * h)
        assert abs(g1[k] - fd) < 1e-6 * scale


def test_compile_command_without_native_code_says_so(monkeypatch, capsys):
    from pilotbdft.cli import main
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")
    assert main(["compile", "--no-muscles", "--no-bare"]) == 0
    assert "no native code" in capsys.readouterr().out


_USES = """
from pilotbdft.analysis import native
from pilotbdft.analysis.activations.optimize import prepare
from pilotbdft.analysis.steady.space import model_jacobian
from pilotbdft.analysis.steady.sweep import SweepRunner
from pilotbdft.pilot.assembly import build_pilot_model
pm = build_pilot_model()
SweepRunner(pm).warm_up()     # the rates and the Jacobian, as the main job's sweep
prepare(pm)                   # the cost graphs, with the adjoint library
print(sorted(p.name.rsplit("_", 1)[0] for p in native.libraries()))
print(model_jacobian(pm.equations()).class_name())
"""


@pytest.mark.slow
@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_compile_command_fills_the_cache_the_main_job_reads(tmp_path):
    """`pilotbdft compile` on an empty cache (about a minute): it lists the libraries,
    and a later process finds the model's Jacobian there without compiling anything."""
    env = {**os.environ, "PILOTBDFT_CACHE_DIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-m", "pilotbdft", "compile"], env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in ("cvodes_dae_", "lin_", "ode_"):
        assert name in done.stdout, done.stdout
    # as in a `pilotbdft` process: the reduction's BLAS results, and with them the oracle's
    # constants and the library's name, differ at round-off with the thread count
    later = subprocess.run([sys.executable, "-c", _USES], env={**env, "OPENBLAS_NUM_THREADS": "1"},
                           capture_output=True, text=True, timeout=300)
    assert later.returncode == 0, later.stderr[-2000:]
    lines = later.stdout.strip().splitlines()
    assert lines[-1] == "External" and lines[-2] == "['cvodes_dae', 'lin', 'ode']", lines
    assert "compiling" not in later.stderr, later.stderr


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_beside_compiles_libraries_at_the_same_time_and_waits_for_them(cache, tmp_path, monkeypatch):
    """Two new functions under `beside`: their compiler runs overlap in time (a wrapper
    around the real compiler logs start and end), `native` inside the block does not
    wait for a compiler still running (the function itself), and when the block ends no
    compile thread is left and both libraries load; numbers as the VM's."""
    log = tmp_path / "runs"
    cc = tmp_path / "cc.sh"
    cc.write_text(f"#!/bin/sh\necho start $(date +%s.%N) >> {log}\nsleep 1\n"
                  f"{nat._compiler()} \"$@\"\nrc=$?\necho end $(date +%s.%N) >> {log}\nexit $rc\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    f, g = _fn(scale=5.0), _fn(scale=6.0)
    with nat.beside([f, g]):
        assert nat.native(f) is f                             # its compiler sleeps 1 s first
    assert not [t for t in threading.enumerate() if t.name.startswith("compile ")]
    events = [line.split() for line in log.read_text().splitlines()]
    starts = sorted(float(t) for kind, t in events if kind == "start")
    ends = sorted(float(t) for kind, t in events if kind == "end")
    assert len(starts) == len(ends) == 2 and starts[1] < ends[0]   # they overlapped
    x, p = np.ones(3), np.ones(2)
    for fn in (f, g):
        assert nat.native(fn).class_name() == "External"
        np.testing.assert_array_equal(np.array(nat.native(fn)(x, p)), np.array(fn(x, p)))
    assert len(log.read_text().splitlines()) == 4             # loaded, not compiled again
