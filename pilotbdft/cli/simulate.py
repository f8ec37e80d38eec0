"""Time histories of the arm and stick."""
from __future__ import annotations


import numpy as np

import fnmatch

from ..jobs._base import atomic_path
from ._common import UserError, a0_for, checked, load_params, model_opt, muscles_of, muscles_opt, out_folder

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft simulate`: check every option, integrate, write, report."""
    from ..plotting import time_histories
    from ..bondgraph import BondGraphError, simulate
    from ..pilot.assembly import build_pilot_model
    for name in ("duration", "stick_angle0", "accel_amplitude", "accel_freq", "kp", "kv", "alpha"):
        setattr(args, name, checked(getattr(args, name), name))
    out = out_folder(args.out)
    pm = build_pilot_model(load_params(args), with_pilot=not args.bare, gravity=not args.no_gravity,
                           soft_pivot=not args.exact_pivot,
                           activation_dynamics=args.activation_dynamics, muscles=muscles_of(args))
    eq, n_out = pm.equations(), int(args.duration * 200) + 1
    wanted = _outputs(pm, eq)
    _check_memory(n_out, eq, wanted)
    params, x0 = _params_and_start(pm, args, out)
    try:
        ds = simulate(eq, args.duration, n_out=n_out, x0=x0, params=params, inputs=_inputs(args),
                      outputs=wanted, rtol=1e-7, atol=1e-9)
    except (BondGraphError, ValueError) as exc:
        raise UserError(f"simulation failed: {exc}") from None
    except RuntimeError as exc:
        _solver_failed(exc)
    stick = f"state:{pm.stick_state}"
    _write(ds, out, args.format, stick)
    with atomic_path(out / "simulation.png") as tmp:
        time_histories(ds, tmp, stick, "Stick angle, " + ("pilot" if pm.with_pilot else "bare stick"))
    th = ds[stick].values[:, 0]
    print(f"simulated {args.duration} s ({ds.attrs['wall_time_s']:.2f} s wall): stick angle "
          f"{th[0]:.4f} -> {th[-1]:.4f} rad; files in {out}/")
    return 0


def _outputs(pm, eq):
    wanted = ["*.rotation"] + (["pivot.deflection"] if pm.soft_pivot else ["pivot_exact.violation"])
    wanted += ["*.a", "*.tension"] if pm.muscles else []
    return [w for w in wanted if any(fnmatch.fnmatchcase(k, w) for k in eq.outputs)]


def _check_memory(n_out, eq, wanted):
    """The whole history is held (states, outputs) about four times over (CasADi, numpy,
    xarray, the CSV text): refuse before starting when that exceeds the budget."""
    from ..jobs._base import JobError, check_memory
    width = eq.nx + sum(int(np.prod(eq.outputs[k].shape)) for k in eq.outputs
                        if any(fnmatch.fnmatchcase(k, w) for w in wanted))
    try:
        check_memory(n_out * width * 8 * 4, f"--duration with {n_out} output points",
                     "simulate a shorter duration")
    except JobError as exc:
        raise UserError(str(exc)) from None


def _params_and_start(pm, args, out):
    params = {"alpha": args.alpha}
    if pm.muscles:
        a0 = a0_for(pm, args, args.kp, args.kv, args.alpha, out)[0] if args.a0 or args.optimize \
            else np.full(len(pm.muscles), 0.05)
        params.update(a0=a0, kp=args.kp, kv=args.kv)
    x0 = pm.initial_state(args.stick_angle0)
    if args.activation_dynamics:  # start the activations at a0
        for mu, a in zip(pm.muscles, params["a0"]):
            x0[f"{mu['name']}.activation_state"] = [a]
    return params, x0


def _inputs(args):
    import casadi as ca
    A, f = args.accel_amplitude, args.accel_freq
    return {"airframe_accel": (lambda t: ca.vertcat(0, 0, A * ca.sin(2 * ca.pi * f * t)))} if A else {}


def _solver_failed(exc):
    from ..analysis import interrupt
    if interrupt.requested():
        raise KeyboardInterrupt from None
    from ..analysis.bdft import SolverError
    raise SolverError("simulation", str(exc).strip().splitlines()[-1][:200]) from None


def _write(ds, out, fmt, stick):
    if fmt == "csv":
        with atomic_path(out / "simulation.csv") as tmp:
            _flat_csv(ds, tmp, stick)
    else:
        from ..io.netcdf import write_netcdf
        write_netcdf(_with_units(ds, stick), out / "simulation.nc")


# unit of a simulation variable by the last part of its name (states and outputs)
_UNITS = {"spring": "1", "attitude": "1", "position": "m", "C": "m", "PE": "m", "J": "N*m*s",
          "J_axis": "N*m*s", "rotation": "rad", "deflection": "m", "violation": "m/s",
          "a": "1", "activation_state": "1", "tension": "N", "work": "J"}
_AXES = {3: "xyz", 4: "wxyz"}   # vectors in their frame's axes; quaternions (w, x, y, z)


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
            raise UserError(f"simulate: no unit known for {k!r}; use --format netcdf")
        comps = [""] if a.shape[1] == 1 else [f"_{c}" for c in _AXES.get(a.shape[1], range(a.shape[1]))]
        cols.extend(a.T)
        names.extend(csv_column(base + c, unit) for c in comps)
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="")


def register(sub):
    """Add this command's parser."""
    s = sub.add_parser("simulate", help="time histories of the arm + stick")
    model_opt(s)
    muscles_opt(s)
    s.add_argument("--duration", default="3.0")
    s.add_argument("--stick-angle0", default="0.02", help="initial stick angle [rad]")
    s.add_argument("--accel-amplitude", default="0.0",
                   help="lateral airframe acceleration amplitude [m/s^2] (0: free response)")
    s.add_argument("--accel-freq", default="2.0", help="lateral acceleration frequency [Hz]")
    s.add_argument("--a0", help="activations (value, list or file); default 0.05 each")
    s.add_argument("--optimize", action="store_true", help="optimise a0 first")
    s.add_argument("--kp", default="0.0")
    s.add_argument("--kv", default="0.0")
    s.add_argument("--alpha", default="1.0")
    s.add_argument("--bare", action="store_true")
    s.add_argument("--no-gravity", action="store_true")
    s.add_argument("--exact-pivot", action="store_true",
                   help="close the loop exactly (Lagrange multiplier) instead of the stiff C + R")
    s.add_argument("--activation-dynamics", action="store_true",
                   help="excitation -> activation dynamics (10 ms up, 40 ms down)")
    s.add_argument("--format", default="csv", choices=["csv", "netcdf"])
    s.add_argument("--out", default="results/simulate")
    s.set_defaults(fn=run)
