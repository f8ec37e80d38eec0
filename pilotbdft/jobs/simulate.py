"""Job: time histories of the arm + stick (free response, or forced along an axis).

The pilot is built with the given model options, started at rest in a consistent pose with
the stick at `stick_angle0`, and integrated by CVODES over `duration`; the activations are
fixed, given or optimised (eq. 59), and the reflex stretch follows the model's reading
(`analysis.operating.reflex_params`). Writes `simulation.csv` (unit-tagged columns, the
stick angle as `stick_angle_rad`) or `simulation.nc`, and `simulation.png`.
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.io.files import atomic_path
from pilotbdft.jobs._base import JobError, Outputs, check_memory, no_progress
from pilotbdft.jobs.activations import FIXED_A0

__all__ = ["run_simulation", "Scenario", "FORMATS"]

FORMATS = ("csv", "netcdf")
SAMPLES_PER_S = 200

# unit of a simulation variable by the last part of its name (states and outputs)
_UNITS = {"spring": "1", "attitude": "1", "position": "m", "C": "m", "PE": "m", "J": "N*m*s",
          "J_axis": "N*m*s", "rotation": "rad", "deflection": "m", "violation": "m/s",
          "a": "1", "activation_state": "1", "tension": "N", "work": "J"}
_AXES = {3: "xyz", 4: "wxyz"}   # vectors in their frame's axes; quaternions (w, x, y, z)


@dataclass(frozen=True)
class Scenario:
    """What is simulated: how long, from which stick angle, under which excitation.

    Parameters
    ----------
    duration : float
        Simulated time, s.
    stick_angle0 : float
        Initial stick angle, rad (the arm follows it, at rest).
    accel_amplitude : float
        Airframe acceleration amplitude, m/s^2 (0: the free response).
    accel_freq : float
        Excitation frequency, Hz.
    axis : str
        A registered excitation axis (`vehicle.excitation`).

    Examples
    --------
    >>> Scenario(accel_amplitude=1.0).axis
    'lateral'
    """
    duration: float = 3.0
    stick_angle0: float = 0.02
    accel_amplitude: float = 0.0
    accel_freq: float = 2.0
    axis: str = "lateral"


FREE_RESPONSE = Scenario()
AT_REST = Setting(kp=0.0)   # the default setting: no reflex


@recorded("run_simulation")
def run_simulation(out, params=None, *, scenario=FREE_RESPONSE, setting=AT_REST,
                   activations=FIXED_A0, model=None, fmt="csv",
                   progress=no_progress) -> xr.Dataset:
    """Simulate the arm + stick and write the time histories in the output folder.

    Writes `simulation.csv` (unit-tagged columns, the stick angle as `stick_angle_rad`) or
    `simulation.nc`, and `simulation.png`.

    Parameters
    ----------
    out : str, Path or Outputs
        The output folder (`Outputs.plots` off: no simulation.png).
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    scenario : Scenario
        Duration, initial stick angle and airframe excitation (default: 3 s of free
        response from 0.02 rad).
    setting : Setting
        Reflex gains kp, kv and alpha (its amplitude is not used: the excitation is the
        scenario's). Default: kp = kv = 0, alpha = 1.
    activations : Activations
        a0, fixed (default `jobs.activations.DEFAULT_A0` for every muscle) or, with ``a0=None``, optimised
        by eq. (59) and kept in the output folder's result store.
    model : ModelOptions, optional
        How the model is built (with_pilot, gravity, soft_pivot, activation_dynamics,
        muscles, ...; default `ModelOptions()`).
    fmt : {"csv", "netcdf"}
        Format of the time histories.
    progress : callable
        Progress-bar factory for an optimisation (default: none).

    Returns
    -------
    xarray.Dataset
        The time histories, units on every variable; ``attrs["stick_variable"]`` names
        the stick angle.

    Examples
    --------
    >>> import tempfile
    >>> ds = run_simulation(tempfile.mkdtemp(), scenario=Scenario(duration=0.1))
    >>> ds[ds.attrs["stick_variable"]].attrs["units"]
    'rad'
    """
    from pilotbdft.bondgraph import BondGraphError, simulate
    from pilotbdft.pilot.assembly import build_pilot_model
    outputs = Outputs.of(out)
    out = Path(outputs.folder)
    pm = build_pilot_model(params, model)
    eq, n_out = pm.equations(), int(scenario.duration * SAMPLES_PER_S) + 1
    wanted = _outputs(pm, eq)
    _check_memory(n_out, eq, wanted)
    pvec, x0 = _params_and_start(pm, out, activations, setting, scenario.stick_angle0, progress)
    try:
        ds = simulate(eq, scenario.duration, n_out=n_out, x0=x0, params=pvec, outputs=wanted,
                      inputs=_inputs(scenario), rtol=1e-7, atol=1e-9)
    except (BondGraphError, ValueError) as exc:
        raise JobError(f"simulation failed: {exc}") from None
    except RuntimeError as exc:
        _solver_failed(exc)
    stick = f"state:{pm.stick_state}"
    ds = _with_units(ds, stick)
    _write(ds, out, fmt, stick)
    if outputs.plots:
        from pilotbdft.plotting import time_histories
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


def _params_and_start(pm, out, activations, setting, stick_angle0, progress):
    """The parameter vector (l_op by the model's reflex reading) and the initial state."""
    from pilotbdft.analysis.operating import reflex_params
    eq = pm.equations()
    values = {"alpha": setting.alpha}
    if pm.muscles:
        a = activations.resolve(pm, out, setting, progress)[0]
        values.update(a0=a, kp=setting.kp, kv=setting.kv)
    x0 = pm.initial_state(stick_angle0)
    if pm.options.activation_dynamics:  # start the activations at a0
        for mu, a in zip(pm.muscles, values["a0"]):
            x0[f"{mu['name']}.activation_state"] = [a]
    return reflex_params(pm, eq.param_vector(values)), x0


def _inputs(scenario):
    import casadi as ca
    from pilotbdft.vehicle.excitation import get_axis
    amplitude, freq = scenario.accel_amplitude, scenario.accel_freq
    d = ca.DM(get_axis(scenario.axis).vector())
    return {"airframe_accel": (lambda t: amplitude * ca.sin(2 * ca.pi * freq * t) * d)} if amplitude else {}


def _solver_failed(exc):
    from pilotbdft.analysis import interrupt
    if interrupt.requested():
        raise KeyboardInterrupt from None
    from pilotbdft.analysis.steady.marching import SolverError
    raise SolverError("simulation", str(exc).strip().splitlines()[-1][:200]) from None


def _write(ds, out, fmt, stick):
    if fmt not in FORMATS:
        raise JobError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "csv":
        with atomic_path(out / "simulation.csv") as tmp:
            _flat_csv(ds, tmp, stick)
    else:
        from pilotbdft.io.netcdf import write_netcdf
        ds = ds.copy()
        ds["time"].attrs.update(CF_TIME)
        write_netcdf(ds, out / "simulation.nc")


# CF 4.4 wants a time coordinate as "<unit> since <epoch>": simulated time has no calendar
# date, so the epoch is a fixed placeholder (xarray decodes it to datetimes from 1970-01-01;
# open with decode_times=False for seconds)
CF_TIME = {"units": "s since 1970-01-01 00:00:00", "calendar": "standard",
           "standard_name": "time", "axis": "T", "long_name": "simulated time",
           "comment": "seconds from the start of the simulation; the reference date is a "
                      "placeholder, the simulation has no calendar date"}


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
    from pilotbdft.io.netcdf import csv_column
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
