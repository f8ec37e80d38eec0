"""Initial activations a0 by minimising eq. (59)."""
from __future__ import annotations

import numpy as np

from pilotbdft.io.files import atomic_path, atomic_text
from pilotbdft.cli._common import command, checked, checked_list, load_params, model_opt, out_folder, progress

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft optimize`: check every option, optimise each setting, write, report."""
    from pilotbdft.plotting import activation_bars
    from pilotbdft.jobs._base import open_store
    from pilotbdft.jobs.activations import cached_activations
    from pilotbdft.pilot.assembly import build_pilot_model
    kps, alphas, kv = checked_list(args.kp, "kp"), checked_list(args.alpha, "alpha"), checked(args.kv, "kv")
    T, starts = checked(args.duration, "horizon", "--duration"), checked(args.starts, "starts")
    out = out_folder(args.out)
    pm, store, results = build_pilot_model(load_params(args)), open_store(out), []
    for kp in kps:
        for alpha in alphas:
            r = cached_activations(pm, store, progress, method=args.method, kp=kp, kv=kv, alpha=alpha,
                                   T=T, criterion=args.criterion, starts=starts)
            results.append(r)
            _write(out / f"a0_kp{kp:g}_alpha{alpha:g}_{args.method}", r)
            print(f"kp={kp:g} alpha={alpha:g} {args.method}: J={r.J:.6g}, {r.iterations} iterations, "
                  f"{r.evaluations} evaluations, {r.wall_time_s:.1f} s, final posture error "
                  f"{r.posture_error_rad:.4f} rad")
            top = np.argsort(r.a0)[::-1][:3]
            print("  largest a0: " + ", ".join(f"{int(i) + 1} {r.labels[i]} {r.a0[i]:.3f}" for i in top))
    with atomic_path(out / "activations.png") as tmp:
        activation_bars(results, tmp)
    print(f"wrote a0 CSV/JSON and activations.png in {out}/ (results cached in results.sqlite)")
    return 0


def _write(stem, r):
    atomic_text(stem.parent / f"{stem.name}.json", r.to_json())
    atomic_text(stem.parent / f"{stem.name}.csv", "number,muscle,a0\n" + "".join(
        f"{i + 1},{lab},{v:.6f}\n" for i, (lab, v) in enumerate(zip(r.labels, r.a0))))


def register(sub):
    """Add this command's parser."""
    o = command(sub, "optimize", run, "initial activations a0 by minimising eq. (59)", model_opt)
    o.add_argument("--kp", default="0.5")
    o.add_argument("--alpha", default="1")
    o.add_argument("--kv", default="0")
    o.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    o.add_argument("--duration", default="6", help="free-response horizon T, s")
    o.add_argument("--starts", default="1",
                   help="gradient method: number of starts (a0 = 0, 0.05, then random)")
    o.add_argument("--criterion", default="work", choices=["work", "stress"],
                   help="effort term: (sum of muscle work)^2 (eq. 59) or sum of squared muscle stress")
    o.add_argument("--out", default="results/optimize")
