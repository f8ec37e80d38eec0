"""Time histories of the arm and stick."""
from __future__ import annotations

from pilotbdft.cli._common import (activations_of, command, checked, load_params, model_opt, muscles_of,
                      muscles_opt, out_folder, progress)

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft simulate`: check every option, run the simulation job, report."""
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.activations import DEFAULT_A0
    from pilotbdft.jobs.simulate import Scenario, run_simulation
    from pilotbdft.pilot.assembly import ModelOptions
    for name in ("duration", "stick_angle0", "accel_amplitude", "accel_freq", "kp", "kv", "alpha"):
        setattr(args, name, checked(getattr(args, name), name))
    out = out_folder(args.out)
    scenario = Scenario(args.duration, args.stick_angle0, args.accel_amplitude, args.accel_freq,
                        args.axis)
    model = ModelOptions(with_pilot=not args.bare, gravity=not args.no_gravity,
                         soft_pivot=not args.exact_pivot, muscles=muscles_of(args),
                         activation_dynamics=args.activation_dynamics)
    ds = run_simulation(out, load_params(args), scenario=scenario,
                        setting=Setting(args.kp, args.kv, args.alpha), model=model, fmt=args.format,
                        activations=activations_of(args, None if args.optimize else DEFAULT_A0),
                        progress=progress)
    th = ds[ds.attrs["stick_variable"]].values[:, 0]
    print(f"simulated {args.duration} s ({ds.attrs['wall_time_s']:.2f} s wall): stick angle "
          f"{th[0]:.4f} -> {th[-1]:.4f} rad; files in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    from pilotbdft.vehicle.excitation import axis_names
    s = command(sub, "simulate", run, "time histories of the arm + stick", model_opt, muscles_opt)
    s.add_argument("--duration", default="3.0")
    s.add_argument("--stick-angle0", default="0.02", help="initial stick angle [rad]")
    s.add_argument("--accel-amplitude", default="0.0",
                   help="airframe acceleration amplitude [m/s^2] (0: free response)")
    s.add_argument("--accel-freq", default="2.0", help="acceleration frequency [Hz]")
    s.add_argument("--axis", default="lateral", choices=axis_names(),
                   help="direction of the airframe acceleration (vehicle.excitation)")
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
