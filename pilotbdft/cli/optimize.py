"""Initial activations a0 by minimising eq. (59)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pilotbdft.io.files import atomic_path, atomic_text
from pilotbdft.io.provenance import recorded
from pilotbdft.cli._common import command, checked, checked_list, load_params, model_opt, out_folder, progress

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft optimize`: check every option, optimise each setting, write, report."""
    kps, alphas, kv = checked_list(args.kp, "kp"), checked_list(args.alpha, "alpha"), checked(args.kv, "kv")
    T, starts = checked(args.duration, "horizon", "--duration"), checked(args.starts, "starts")
    out = out_folder(args.out)
    search = _Search(tuple(kps), tuple(alphas), kv, args.method, T, args.criterion, starts)
    for r in _optimise(load_params(args), search, out, progress):
        s = r.settings
        print(f"kp={s['kp']:g} alpha={s['alpha']:g} {args.method}: J={r.J:.6g}, {r.iterations} "
              f"iterations, {r.evaluations} evaluations, {r.wall_time_s:.1f} s, final posture "
              f"error {r.posture_error_rad:.4f} rad")
        top = np.argsort(r.a0)[::-1][:3]
        print("  largest a0: " + ", ".join(f"{int(i) + 1} {r.labels[i]} {r.a0[i]:.3f}" for i in top))
    print(f"wrote a0 CSV/JSON and activations.png in {out}/ (results cached in results.sqlite)")
    return 0


@dataclass(frozen=True)
class _Search:
    """The settings optimised (every kp with every alpha) and how."""
    kps: tuple
    alphas: tuple
    kv: float
    method: str
    T: float
    criterion: str
    starts: int


@recorded("optimize")
def _optimise(params, search, out, progress=None) -> list:
    """Optimise a0 for each setting of `search`, writing its JSON and CSV and the bar chart
    into `out`; the JSON files carry the run's history and inputs hash (io.provenance)."""
    from pilotbdft.plotting import activation_bars
    from pilotbdft.jobs._base import open_store
    from pilotbdft.jobs.activations import cached_activations
    from pilotbdft.pilot.assembly import build_pilot_model
    pm, store, results = build_pilot_model(params), open_store(out), []
    for kp in search.kps:
        for alpha in search.alphas:
            r = cached_activations(pm, store, progress, method=search.method, kp=kp, kv=search.kv,
                                   alpha=alpha, T=search.T, criterion=search.criterion,
                                   starts=search.starts)
            results.append(r)
            _write(out / f"a0_kp{kp:g}_alpha{alpha:g}_{search.method}", r)
    with atomic_path(out / "activations.png") as tmp:
        activation_bars(results, tmp)
    return results


def _write(stem, r):
    import json
    from pilotbdft.io.files import write_json
    write_json(stem.parent / f"{stem.name}.json", json.loads(r.to_json()))   # strict, units, history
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
