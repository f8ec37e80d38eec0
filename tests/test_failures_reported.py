"""Failures are reported, never hidden: solver calls leave the process's stderr alone
(other threads write there too), SUNDIALS is quieted by its own option while the failure
still ends as an exception, and the fallbacks of the DAE start and the netCDF writer
warn."""
from __future__ import annotations

import os
import sys
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.solver_errors import SolverError, solver_call


def test_a_solver_call_leaves_the_process_stderr_alone(capfd):
    """What another thread (or C code) writes to file descriptor 2 during a solver call
    reaches the user: stderr is not pointed at /dev/null."""
    def call():
        os.write(2, b"seen during the call\n")
        return 1
    assert solver_call("probe", call) == 1
    assert "seen during the call" in capfd.readouterr().err


def _stiff_pendulum():
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    xdot = ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - 0.1 * x[1])
    return SimpleNamespace(t=t, x=x, u=ca.SX.sym("u", 0), p=p, xdot=xdot)


def test_a_cvodes_failure_is_an_error_and_prints_nothing(capfd):
    """A step limit that cannot be met: SolverError naming the cause, no SUNDIALS line
    on stderr (neither through Python's sys.stderr nor the descriptor)."""
    from pilotbdft.analysis.compiled import free_integrator
    F = free_integrator(_stiff_pendulum(), np.array([0.0, 50.0]), max_num_steps=3)
    with pytest.raises(SolverError, match="step limit") as info:
        solver_call("free response", F, x0=[1.0, 0.0], p=[100.0])
    assert isinstance(info.value.__cause__, RuntimeError)     # the cause kept
    sys.stderr.flush()
    err = capfd.readouterr().err
    assert "At t" not in err and "mxstep" not in err, err


def test_the_dae_start_fallback_warns():
    """A torn nonlinear loop whose algebraic equation has no root at x0: Newton fails, a
    RuntimeWarning says so (it used to fall back to z = 0 silently), then IDAS fails."""
    from pilotbdft.bondgraph import BondGraphError
    from pilotbdft.bondgraph.simulate import simulate
    from test_engine_causality import generate, loop_circuit
    eq = generate(loop_circuit(r1=lambda f, s: 100.0 + f ** 2))   # E = 10 V cannot drive it
    assert eq.is_dae
    with pytest.warns(RuntimeWarning, match="no algebraic variables consistent"):
        with pytest.raises(BondGraphError, match="integration failed"):
            simulate(eq, t_grid=np.linspace(0.0, 1.0, 5))


def test_netcdf_without_units_warns(tmp_path):
    import xarray as xr
    from pilotbdft.cli._common import write_netcdf
    ds = xr.Dataset({"mystery": ("x", np.arange(3.0))}, coords={"x": np.arange(3)})
    with pytest.warns(RuntimeWarning, match="without CF annotations"):
        write_netcdf([ds], tmp_path / "m.nc")
    assert (tmp_path / "m.nc").exists()
