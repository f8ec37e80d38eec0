"""Native code for CasADi functions (analysis/native.py): the same numbers as CasADi's
virtual machine, a disk cache keyed by the function, and a quiet fallback."""
from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis import native as nat


def _fn(scale=1.0):
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    y = ca.vertcat(ca.sin(x[0]) * p[0], x[1] * x[2] + p[1] ** 2, scale * ca.exp(-x[2]))
    return ca.Function("toy_rates", [x, p], [y])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(nat, "_LOADED", {})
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


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_compile_later_returns_now_and_a_detached_process_installs_the_library(cache):
    """wait=False: the function itself now; a low-priority process compiles it (a tiny
    function: seconds) and the next call loads the library. A second request while the
    marker exists starts no second process."""
    import time
    f = _fn(scale=3.0)
    assert nat.native(f, wait=False) is f
    markers = list((cache / "native").glob("*.pending"))
    assert len(markers) == 1
    assert nat.native(f, wait=False) is f                     # under way: not started again
    deadline = time.time() + 60
    while time.time() < deadline and not list((cache / "native").glob("toy_rates_*.so")):
        time.sleep(0.2)
    while time.time() < deadline and list((cache / "native").glob("*.pending")):
        time.sleep(0.2)
    g = nat.native(f, wait=False)
    assert g.class_name() == "External"
    np.testing.assert_array_equal(np.array(g(np.ones(3), np.ones(2))), np.array(f(np.ones(3), np.ones(2))))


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
    monkeypatch.setattr(nat, "_LOADED", {})                    # as in a later process
    assert nat.native_library("toy_lib", "toy key", lambda: built.append(2) or [f, g]) == path
    assert built == [1]
    monkeypatch.setenv("PILOTBDFT_NATIVE", "0")
    assert nat.native_library("toy_lib", "other key", lambda: [f]) is None


def test_one_background_library_of_a_name_at_a_time(cache):
    """While a library of a name is being compiled (a fresh marker), a request for another
    library of that name (another model) starts no second compilation: no storm of
    compilers when many new models come at once."""
    folder = cache / "native"
    folder.mkdir(parents=True)
    (folder / "toy_lib_0123.pending").write_text("")
    built = []
    assert nat.native_library("toy_lib", "a new key", lambda: built.append(1) or [_fn()],
                              wait=False) is None
    assert built == [] and [m.name for m in folder.glob("*.pending")] == ["toy_lib_0123.pending"]


def _toy_pendulum():
    """A damped pendulum with a cost quadrature, as the equations free_integrator takes."""
    from types import SimpleNamespace
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 0), ca.SX.sym("p", 3)
    xdot = ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1])
    return SimpleNamespace(t=t, x=x, u=u, p=p, xdot=xdot), ca.vertcat(x[0] ** 2, p[2] * x[1] ** 2)


@pytest.mark.skipif(nat._compiler() is None, reason="no C compiler")
def test_native_integrator_equals_the_vm_one_and_its_gradient_the_differences(cache):
    """free_integrator(native=True): the first call returns CasADi's VM oracle and compiles
    the oracle with the functions CVODES derives from it in the background; once the
    library exists every function CVODES calls (forward and adjoint) is native, and J and
    its adjoint gradient equal the VM's to round-off; the gradient equals fourth-order
    central differences of J (h = 1e-2: truncation ~h^4 J^(5) / 30 ~ 1e-9; J's error at
    rtol 1e-10, over h, ~1e-8: 1e-6 of the largest component allows both)."""
    import time
    from pilotbdft.analysis.compiled import free_integrator
    eq, quad = _toy_pendulum()

    def cost(native):
        F = free_integrator(eq, np.array([0.0, 3.0]), 1e-10, 1e-12, quadrature=quad,
                            linear_solver="lapacklu", native=native)
        p = ca.MX.sym("p", 3)
        J = ca.sum1(F(x0=[0.8, 0.0], p=p)["qf"])
        return ca.Function("fg", [p], [J, ca.gradient(J, p)])
    vm = cost(False)
    first = cost(True)                                        # nothing compiled yet: the VM
    assert "External" not in {f.class_name() for f in first.find_functions()}
    deadline = time.time() + 120
    while time.time() < deadline and (not list((cache / "native").glob("cvodes_dae_*.so"))
                                      or list((cache / "native").glob("*.pending"))):
        time.sleep(0.2)
    fast = cost(True)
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


def test_background_compile_yields_to_the_job():
    """The detached compiler runs at nice 19 and, where the kernel groups sessions
    (autogroup), with its group at 19 too: read back in a child process."""
    import subprocess
    import sys
    code = ("import os; from pilotbdft.analysis.native import _lowest_priority; "
            "_lowest_priority(); print(os.nice(0)); "
            "p = '/proc/self/autogroup'; print(open(p).read().split()[-1] if os.path.exists(p) else 'none')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         start_new_session=True, check=True).stdout.split()
    assert int(out[0]) == 19
    assert out[1] in ("19", "none")
