"""BDFT envelope over sampled pilots."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ._common import UserError, floats, load_params, freqs_of, write_netcdf, model_opt


def run(args):
    """`pilotbdft population`: parse, run the job, report."""
    from ..analysis.population import Spread, envelope_plot, population_bdft
    from ..analysis.sweep import Setting
    freqs = freqs_of(args)
    if args.n < 1:
        raise UserError(f"--n must be >= 1, got {args.n}")
    if args.alpha <= 0:
        raise UserError("--alpha must be > 0")
    params = load_params(args)
    a0 = None
    if args.a0:
        vals = floats(args.a0, "a0")
        n = len(params.enabled_muscles)
        a0 = vals * n if len(vals) == 1 else vals
        if len(a0) != n or not all(0 <= v <= 1 for v in a0):
            raise UserError(f"--a0: need {n} activations in [0, 1]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm
    with tqdm(total=args.n, desc="pilots", unit="pilot", file=sys.stderr) as bar:
        ds = population_bdft(params, args.n, Setting(args.kp, args.kv, args.alpha), freqs, a0,
                             seed=args.seed, spread=Spread(args.mass_cv, args.stiffness_cv,
                                                           args.strength_cv),
                             workers=args.workers, on_done=lambda r: bar.update(1))
    write_netcdf([ds], out / "population.nc")
    envelope_plot(ds, out / "envelope.png")
    g = ds["gain"].values
    rows = ["frequency_hz,gain_min,gain_median,gain_max"]
    rows += [f"{f:.6g},{lo:.6g},{md:.6g},{hi:.6g}" for f, lo, md, hi in
             zip(freqs, np.nanmin(g, 0), np.nanmedian(g, 0), np.nanmax(g, 0))]
    (out / "envelope.csv").write_text("\n".join(rows) + "\n")
    i = int(np.nanargmax(np.nanmax(g, 0)))
    print(f"{args.n} pilots: peak gain {np.nanmin(g[:, i]):.4f}-{np.nanmax(g[:, i]):.4f} "
          f"rad/(m/s^2) at {freqs[i]:.2f} Hz; files envelope.png, envelope.csv, population.nc in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    po = sub.add_parser("population", help="BDFT envelope over sampled pilots")
    model_opt(po)
    po.add_argument("--n", type=int, default=10, help="number of pilots")
    po.add_argument("--kp", type=float, default=0.5)
    po.add_argument("--kv", type=float, default=0.0)
    po.add_argument("--alpha", type=float, default=1.0)
    po.add_argument("--freqs", default="0.8:8:12")
    po.add_argument("--a0", help="fixed activations for every pilot (default: optimise each)")
    po.add_argument("--mass-cv", type=float, default=0.15, help="log-normal sigma of body mass")
    po.add_argument("--stiffness-cv", type=float, default=0.30, help="sigma of joint stiffness/damping")
    po.add_argument("--strength-cv", type=float, default=0.20, help="sigma of muscle strength")
    po.add_argument("--seed", type=int, default=0)
    po.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    po.add_argument("--out", default="results/population")
    po.set_defaults(fn=run)
