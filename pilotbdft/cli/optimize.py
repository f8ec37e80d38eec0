"""Initial activations a0 by minimising eq. (59)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ._common import floats, load_params, model_opt


def run(args):
    """`pilotbdft optimize`: parse, run the job, report."""
    from ..analysis.optimize import optimize_activations
    from ..analysis.plots import activation_bars
    from ..pilot.assembly import build_pilot_model
    pm = build_pilot_model(load_params(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for kp in floats(args.kp, "kp"):
        for alpha in floats(args.alpha, "alpha"):
            from tqdm import tqdm
            with tqdm(desc=f"kp={kp:g} alpha={alpha:g} {args.method}", unit="eval", file=sys.stderr) as bar:
                def cb(i, J):
                    bar.update(1)
                    bar.set_postfix(J=f"{J:.4g}")
                r = optimize_activations(pm, args.method, kp=kp, kv=args.kv, alpha=alpha,
                                         T=args.duration, callback=cb, criterion=args.criterion,
                                         starts=max(1, args.starts))
            results.append(r)
            tag = f"kp{kp:g}_alpha{alpha:g}_{args.method}"
            (out / f"a0_{tag}.json").write_text(r.to_json())
            with (out / f"a0_{tag}.csv").open("w") as fh:
                fh.write("number,muscle,a0\n")
                for i, (lab, v) in enumerate(zip(r.labels, r.a0)):
                    fh.write(f"{i + 1},{lab},{v:.6f}\n")
            print(f"kp={kp:g} alpha={alpha:g} {args.method}: J={r.J:.6g}, {r.iterations} iterations, "
                  f"{r.evaluations} evaluations, {r.wall_time_s:.1f} s, final posture error "
                  f"{r.posture_error_rad:.4f} rad")
            top = np.argsort(r.a0)[::-1][:3]
            print("  largest a0: " + ", ".join(f"{int(i) + 1} {r.labels[i]} {r.a0[i]:.3f}" for i in top))
    activation_bars(results, out / "activations.png")
    print(f"wrote a0 CSV/JSON and activations.png in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    o = sub.add_parser("optimize", help="initial activations a0 by minimising eq. (59)")
    model_opt(o)
    o.add_argument("--kp", default="0.5")
    o.add_argument("--alpha", default="1")
    o.add_argument("--kv", type=float, default=0.0)
    o.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    o.add_argument("--duration", type=float, default=6.0, help="free-response horizon T, s")
    o.add_argument("--starts", type=int, default=1,
                   help="gradient method: number of starts (a0 = 0, 0.05, then random)")
    o.add_argument("--criterion", default="work", choices=["work", "stress"],
                   help="effort term: (sum of muscle work)^2 (eq. 59) or sum of squared muscle stress")
    o.add_argument("--out", default="results/optimize")
    o.set_defaults(fn=run)
