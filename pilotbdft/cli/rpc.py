"""`pilotbdft rpc`: pilot-vehicle coupling (PAO) margins per setting."""
from __future__ import annotations

import sys

from ._common import UserError, load_params, model_opt, out_folder
from ._rpc_options import check_a0, kv_of, setting_opts, settings_of


def run(args):
    """Parse, run the rpc job, report."""
    from ..jobs.rpc import run_rpc
    from ..vehicle import VehicleError, load_vehicle
    try:
        vehicle = load_vehicle(args.vehicle)
    except VehicleError as exc:
        raise UserError(f"--vehicle: {exc}") from None
    settings, kv = settings_of(args), kv_of(args)
    out = out_folder(args.out)
    params = load_params(args)
    check_a0(args, params)
    print(f"vehicle: {vehicle.name}; {len(settings)} setting(s) ...", file=sys.stderr)
    from tqdm import tqdm
    with tqdm(total=len(settings), desc="settings", unit="setting", file=sys.stderr) as bar:
        ds = run_rpc(params, vehicle=vehicle, settings=settings, kv=kv, a0=args.a0,
                 out=out, store_dir=args.cache and out_folder(args.cache, "--cache"), progress=bar)
    for i, s in enumerate(ds["setting"].values):
        print(f"{s}: {'stable' if ds['stable'].values[i] else 'UNSTABLE'}, gain margin "
              f"{float(ds['gain_margin'][i]):.3g} (critical gearing {float(ds['critical_gearing'][i]):.3g} "
              f"{vehicle.gearing_unit}) at {float(ds['critical_frequency'][i]):.3g} Hz, "
              f"phase margin {float(ds['phase_margin'][i]):.3g} deg")
    print(f"wrote margins.json, margins.csv, loop.nc, nyquist.png, bode.png in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    p = sub.add_parser("rpc", help="pilot-vehicle coupling margins (gain/phase margin, critical gearing)",
                       description="Close the loop stick -> vehicle -> specific force -> pilot BDFT -> "
                                   "stick and report its margins. Example: pilotbdft rpc --out results/rpc")
    model_opt(p)
    setting_opts(p, "reflex gain(s) (default: the chapter's two settings)",
                 "stiffness-damping factor(s); every (kp, alpha) combination is run")
    p.add_argument("--vehicle", help="vehicle file (.toml, .npz, .mat); default: the shipped example hover model")
    p.add_argument("--out", default="results/rpc", help="output directory (default results/rpc)")
    p.set_defaults(fn=run)
