"""BDFT over a grid of (kp, alpha): netCDF, overlaid Bode, trends."""
from __future__ import annotations

from functools import partial

from pilotbdft.cli._common import (activations_of, checked, checked_list, command, freqs_of, load_params, model_opt,
                      muscles_of, muscles_opt, out_folder, progress, sweep_opts, wrote)

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft study`: check every option, run the job, report."""
    from pilotbdft.analysis.steady.sweep import SweepOptions
    from pilotbdft.jobs.study import grid, run_study
    from pilotbdft.pilot.assembly import ModelOptions
    freqs, kps, alphas = freqs_of(args), checked_list(args.kp, "kp"), checked_list(args.alpha, "alpha")
    kv, amp, tol = checked(args.kv, "kv"), checked(args.amplitude, "amplitude"), checked(args.tol, "tol")
    out = out_folder(args.out)
    ds = run_study(out, freqs, grid(kps, alphas, kv, amp), params=load_params(args),
                   model=ModelOptions(muscles=muscles_of(args)), sweep=SweepOptions(tol=tol),
                   activations=activations_of(args), progress=progress)
    print(f"{'setting':<24} {'resonance [Hz]':>14} {'peak gain':>10} {'gain < 1 Hz':>11}")
    for i, label in enumerate(ds["setting_label"].values):
        print(f"{label:<24} {ds['resonance_hz'].values[i]:>14.2f} {ds['peak_gain'].values[i]:>10.4f} "
              f"{ds['low_freq_gain'].values[i]:>11.4f}")
    return wrote(out, ["study.nc", "trends.csv", "study_bode.png", "bdft.csv", "spectra.csv"],
                 "(finished units in results.sqlite; a rerun reuses them)")


def register(sub):
    """Add this command's parser."""
    command(sub, "study", run, "BDFT for every (kp, alpha): netCDF, overlaid Bode, trends",
            model_opt, muscles_opt, partial(sweep_opts, kp="0,0.5,1.25", alpha="1,5", out="results/study"))
