"""Compare with measured BDFT and identify (kp, alpha)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ._common import UserError, model_opt, muscles_opt, runner_and_a0


def run(args):
    """`pilotbdft fit`: parse, run the job, report."""
    from ..plotting import bode
    from ..analysis.study import MeasuredDataError, comparison_table, identify, read_measured
    from ..analysis.sweep import Setting
    try:
        meas = read_measured(args.measured)
    except MeasuredDataError as exc:
        raise UserError(f"--measured: {exc}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pm, runner, a0_of = runner_and_a0(args, out)
    import pandas as pd
    rows, fitted = [], []
    for task in meas.tasks():
        m = meas.select(task)
        def cb(i, kp, alpha, err):
            print(f"  [{task}] evaluation {i}: kp={kp:.3f} alpha={alpha:.3f} misfit {err:.4f} decades",
                  file=sys.stderr)
        kp, alpha, err, n = identify(runner, m, a0_of, kp_bounds=(args.kp_min, args.kp_max),
                                     alpha_bounds=(args.alpha_min, args.alpha_max),
                                     grid=(args.grid, args.grid), progress=cb)
        ds = runner.run(Setting(kp, 0.0, alpha), np.unique(m.frequency_hz), a0_of(kp, 0.0, alpha))
        fitted.append(ds)
        for r in comparison_table(ds, m):
            rows.append({"task": task, "kp": kp, "alpha": alpha, **r})
        print(f"{task}: best kp = {kp:.3f}, alpha = {alpha:.3f}, RMS log10-gain misfit "
              f"{err:.4f} decades ({n} settings simulated)")
    pd.DataFrame(rows).to_csv(out / "fit.csv", index=False)
    bode(fitted, out / "fit.png", measured=pd.DataFrame({
        "frequency_hz": meas.frequency_hz, "gain_rad_per_mps2": meas.gain,
        "phase_deg": meas.phase_deg, "task": meas.task}), title="Model vs measured BDFT")
    print(f"wrote fit.csv (error per frequency) and fit.png in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    ft = sub.add_parser("fit", help="compare with measured BDFT and identify kp, alpha")
    model_opt(ft)
    muscles_opt(ft)
    ft.add_argument("--measured", required=True,
                    help="CSV: frequency_hz, gain_rad_per_mps2, phase_deg[, task]")
    ft.add_argument("--kp-min", type=float, default=0.0)
    ft.add_argument("--kp-max", type=float, default=2.0)
    ft.add_argument("--alpha-min", type=float, default=0.5)
    ft.add_argument("--alpha-max", type=float, default=8.0)
    ft.add_argument("--grid", type=int, default=4, help="coarse grid points per parameter")
    ft.add_argument("--a0", help="fixed activations instead of the optimiser (much faster)")
    ft.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    ft.add_argument("--out", default="results/fit")
    ft.set_defaults(fn=run)
