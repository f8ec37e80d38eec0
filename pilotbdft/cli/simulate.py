"""Time histories of the arm and stick."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import UserError, load_params, a0_for, write_netcdf, model_opt


def run(args):
    """`pilotbdft simulate`: parse, run the job, report."""
    from ..analysis.plots import time_histories
    from ..bondgraph import BondGraphError, simulate
    from ..pilot.assembly import build_pilot_model
    import casadi as ca
    if args.duration <= 0:
        raise UserError(f"--duration must be > 0 s, got {args.duration}")
    pm = build_pilot_model(load_params(args), with_pilot=not args.bare, gravity=not args.no_gravity,
                           soft_pivot=not args.exact_pivot,
                           activation_dynamics=args.activation_dynamics)
    eq = pm.equations()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = {}
    if pm.muscles:
        a0, _ = a0_for(pm, args, args.kp, args.kv, args.alpha, out) if args.a0 or args.optimize else (np.full(len(pm.muscles), 0.05), None)
        params = {"a0": a0, "kp": args.kp, "kv": args.kv}
    params["alpha"] = args.alpha
    A, f = args.accel_amplitude, args.accel_freq
    inputs = {"airframe_accel": (lambda t: ca.vertcat(0, 0, A * ca.sin(2 * ca.pi * f * t)))} if A else {}
    try:
        x0 = pm.initial_state(args.stick_angle0)
        if args.activation_dynamics:  # start the activations at a0
            for mu, a in zip(pm.muscles, params["a0"]):
                x0[f"{mu['name']}.activation_state"] = [a]
        wanted = ["*.rotation"] + (["pivot.deflection"] if pm.soft_pivot else ["pivot_exact.violation"])
        wanted += ["*.a", "*.tension"] if pm.muscles else []
        ds = simulate(eq, args.duration, n_out=int(args.duration * 200) + 1, x0=x0, params=params,
                      inputs=inputs, outputs=[w for w in wanted if any(
                          __import__("fnmatch").fnmatchcase(k, w) for k in eq.outputs)],
                      rtol=1e-7, atol=1e-9)
    except (BondGraphError, ValueError) as exc:
        raise UserError(f"simulation failed: {exc}") from None
    stick = f"state:{pm.stick_state}"
    if args.format == "csv":
        _flat_csv(ds, out / "simulation.csv")
    else:
        write_netcdf([ds], out / "simulation.nc")
    time_histories(ds, out / "simulation.png", stick, "Stick angle, " + ("pilot" if pm.with_pilot else "bare stick"))
    th = ds[stick].values[:, 0]
    print(f"simulated {args.duration} s ({ds.attrs['wall_time_s']:.2f} s wall): stick angle "
          f"{th[0]:.4f} -> {th[-1]:.4f} rad; files in {out}/")
    return 0


def _flat_csv(ds, path):
    """One column per scalar component (name[i] for vectors), time first."""
    cols, names = [ds["time"].values], ["time_s"]
    for k, v in ds.data_vars.items():
        a = v.values.reshape(len(ds["time"]), -1)
        cols.extend(a.T)
        names.extend([k] if a.shape[1] == 1 else [f"{k}[{i}]" for i in range(a.shape[1])])
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="")


def register(sub):
    """Add this command's parser."""
    s = sub.add_parser("simulate", help="time histories of the arm + stick")
    model_opt(s)
    s.add_argument("--duration", type=float, default=3.0)
    s.add_argument("--stick-angle0", type=float, default=0.02, help="initial stick angle, rad")
    s.add_argument("--accel-amplitude", type=float, default=0.0, help="lateral acceleration, m/s^2")
    s.add_argument("--accel-freq", type=float, default=2.0, help="Hz")
    s.add_argument("--a0", help="activations (value, list or file); default 0.05 each")
    s.add_argument("--optimize", action="store_true", help="optimise a0 first")
    s.add_argument("--kp", type=float, default=0.0)
    s.add_argument("--kv", type=float, default=0.0)
    s.add_argument("--alpha", type=float, default=1.0)
    s.add_argument("--bare", action="store_true")
    s.add_argument("--no-gravity", action="store_true")
    s.add_argument("--exact-pivot", action="store_true",
                   help="close the loop exactly (Lagrange multiplier) instead of the stiff C + R")
    s.add_argument("--activation-dynamics", action="store_true",
                   help="excitation -> activation dynamics (10 ms up, 40 ms down)")
    s.add_argument("--format", default="csv", choices=["csv", "netcdf"])
    s.add_argument("--out", default="results/simulate")
    s.set_defaults(fn=run)
