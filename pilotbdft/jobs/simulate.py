"""Job: time histories of the arm + stick (free response, or forced along an axis).

The pilot is built with the given model options, started at rest in a consistent pose with
the stick at `stick_angle0`, and integrated by CVODES over `duration`; the activations are
fixed, given or optimised (eq. 59), and the reflex stretch follows the model's reading
(`analysis.operating.reflex_params`). Writes `simulation.csv` (unit-tagged columns, the
stick angle as `stick_angle_rad`) or `simulation.nc`, and `simulation.png`.
"""
from __future__ import annotations

import fnmatch
from pathlib import Path

import numpy as np
import xarray as xr

from ..io.files import atomic_path
from ._base import JobError, check_memory, no_progress, open_store

__all__ = ["run_simulation", "FORMATS", "DEFAULT_A0"]

FORMATS = ("csv", "netcdf")
DEFAULT_A0 = 0.05   # assumption: a light, uniform co-contraction when no a0 is given
SAMPLES_PER_S = 200

# unit of a simulation variable by the last part of its name (states and outputs)
_UNITS = {"spring": "1", "attitude": "1", "position": "m", "C": "m", "PE": "m", "J": "N*m*s",
          "J_axis": "N*m*s", "rotation": "rad", "deflection": "m", "violation": "m/s",
          "a": "1", "activation_state": "1", "tension": "N", "work": "J"}
_AXES = {3: "xyz", 4: "wxyz"}   # vectors in their frame's axes; quaternions (w, x, y, z)


def run_simulation(out, params=None, duration=3.0, stick_angle0=0.02, accel_amplitude=0.0,
                   accel_freq=2.0, axis="lateral", a0=None, optimize=False, kp=0.0, kv=0.0,
                   alpha=1.0, fmt="csv", progress=no_progress, **model_options) -> xr.Dataset:
    """Simulate and write the time histories in `out`; returns the Dataset (units on every
    variable). `a0`: a value, list or file (see `jobs.activations`); None with `optimize`
    finds it from eq. (59), else DEFAULT_A0 for every muscle. `model_options`: ModelOptions
    fields (with_pilot, gravity, soft_pivot, activation_dynamics, muscles, ...)."""
    from ..bondgraph import BondGraphError, simulate
    from ..pilot.assembly import build_pilot_model
    from ..plotting import time_histories
    out = Path(out)
    pm = build_pilot_model(params, **model_options)
    eq, n_out = pm.equations(), int(duration * SAMPLES_PER_S) + 1
    wanted = _outputs(pm, eq)
    _check_memory(n_out, eq, wanted)
    pvec, x0 = _params_and_start(pm, out, a0, optimize, kp, kv, alpha, stick_angle0, progress)
    try:
        ds = simulate(eq, duration, n_out=n_out, x0=x0, params=pvec, outputs=wanted,
                      inputs=_inputs(accel_amplitude, accel_freq, axis), rtol=1e-7, atol=1e-9)
    except (BondGraphError, ValueError) as exc:
        raise JobError(f"simulation failed: {exc}") from None
    except RuntimeError as exc:
        _solver_failed(exc)
    stick = f"state:{pm.stick_state}"
    ds = _with_units(ds, stick)
    _write(ds, out, fmt, stick)
    with atomic_path(out / "simulation.png") as tmp:
        time_histories(ds, tmp, stick, "Stick angle, " + ("pilot" if pm.with_pilot else "bare stick"))
    ds.attrs["stick_variable"] = stick
    return ds


def _outputs(pm, eq):
    wanted = ["*.rotation"] + (["pivot.deflection"] if pm.soft_pivot else ["pivot_exact.violation"])
    wanted += ["*.a", "*.tension"] if pm.muscles else []
    return [w for w in wanted if any(fnmatch.fnmatchcase(k, w) for k in eq.outputs)]


def _check_memory(n_out, eq, wanted):
    """The whole history is held (states, outputs) about four times over (CasADi, numpy,
    xarray, the CSV text): refuse before starting when that exceeds the budget."""
    width = eq.nx + sum(int(np.prod(eq.outputs[k].shape)) for k in eq.outputs
                        if any(fnmatch.fnmatchcase(k, w) for w in wanted))
    check_memory(n_out * width * 8 * 4, f"--duration with {n_out} output points",
                 "simulate a shorter duration")


def _params_and_start(pm, out, a0, optimize, kp, kv, alpha, stick_angle0, progress):
    """The parameter vector (l_op by the model's reflex reading) and the initial state."""
    from ..analysis.operating import reflex_params
    from .activations import activations
    eq = pm.equations()
    values = {"alpha": alpha}
    if pm.muscles:
        if a0 is None and not optimize:
            a = np.full(len(pm.muscles), DEFAULT_A0)
        else:
            a = activations(pm, a0, open_store(out), kp, kv, alpha, "gradient", progress)[0]
        values.update(a0=a, kp=kp, kv=kv)
    x0 = pm.initial_state(stick_angle0)
    if pm.options.activation_dynamics:  # start the activations at a0
        for mu, a in zip(pm.muscles, values["a0"]):
            x0[f"{mu['name']}.activation_state"] = [a]
    return reflex_params(pm, eq.param_vector(values)), x0


def _inputs(amplitude, freq, axis):
    import casadi as ca
    from ..analysis.excitation import get_axis
    d = ca.DM(get_axis(axis).vector())
    return {"airframe_accel": (lambda t: amplitude * ca.sin(2 * ca.pi * freq * t) * d)} if amplitude else {}


def _solver_failed(exc):
    from ..analysis import interrupt
    if interrupt.requested():
        raise KeyboardInterrupt from None
    from ..analysis.bdft import SolverError
    raise SolverError("simulation", str(exc).strip().splitlines()[-1][:200]) from None


def _write(ds, out, fmt, stick):
    if fmt not in FORMATS:
        raise JobError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "csv":
        with atomic_path(out / "simulation.csv") as tmp:
            _flat_csv(ds, tmp, stick)
    else:
        from ..io.netcdf import write_netcdf
        write_netcdf(ds, out / "simulation.nc")


def _with_units(ds, stick):
    """The simulation dataset with units on every variable (the stick angle named)."""
    ds = ds.copy()
    for k in ds.data_vars:
        base = str(k).removeprefix("state:").rsplit(".", 1)[-1]
        ds[k].attrs["units"] = "rad" if k == stick else _UNITS.get(base, "1")
        if k == stick:
            ds[k].attrs["long_name"] = "stick angle about the airframe x axis"
    ds["time"].attrs["units"] = "s"
    for d in ds.dims:
        if d != "time":
            ds[d] = (d, range(ds.sizes[d]), {"units": "1", "long_name": "component index"})
    return ds


def _flat_csv(ds, path, stick):
    """One column per scalar component, named with its unit (``time_s``, ``stick_angle_rad``,
    ``humerus.position_x_m``; quaternion and activation columns are dimensionless)."""
    from ..io.netcdf import csv_column
    cols, names = [ds["time"].values], ["time_s"]
    for k, v in ds.data_vars.items():
        a = v.values.reshape(len(ds["time"]), -1)
        base = "stick_angle" if k == stick else str(k).removeprefix("state:")
        unit = "rad" if k == stick else _UNITS.get(base.rsplit(".", 1)[-1])
        if unit is None:
            raise JobError(f"simulate: no unit known for {k!r}; use --format netcdf")
        comps = [""] if a.shape[1] == 1 else [f"_{c}" for c in _AXES.get(a.shape[1], range(a.shape[1]))]
        cols.extend(a.T)
        names.extend(csv_column(base + c, unit) for c in comps)
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="")
