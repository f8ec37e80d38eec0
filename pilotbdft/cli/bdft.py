"""The main job: lateral BDFT of the default pilot (two settings and the bare stick)."""
from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np

from pilotbdft.cli import quick_exit
from pilotbdft.cli._common import (activations_of, checked, command, exports_of, freqs_of, load_params,
                      model_opt, muscles_of, muscles_opt, out_folder, progress, settings_of,
                      sweep_opts)

__all__ = ["run", "register"]


def run(args):
    """`pilotbdft bdft`: check every option, build the job's option objects, run it, report."""
    from pilotbdft.analysis.steady.sweep import SweepOptions
    from pilotbdft.jobs._base import BARE_STICK, Outputs
    from pilotbdft.jobs.bdft import run_bdft
    freqs, amp = freqs_of(args), checked(args.amplitude, "amplitude")
    settings = settings_of(args, amplitude=amp)
    settings += [] if args.no_bare else [replace(BARE_STICK, amplitude=amp)]
    out, cycles = out_folder(args.out), checked(args.max_cycles, "max_cycles")
    sweep = SweepOptions(solver=args.solver, tol=checked(args.tol, "tol"), max_cycles=cycles,
                         axis=args.axis)
    if args.linear:
        return _linear(args, out, freqs, settings)
    outputs = Outputs(out, tuple(exports_of(p) for p in args.export),
                      model_name=str(args.model or "default"))
    ds = run_bdft(outputs, freqs, settings, params=load_params(args), model=_model(args),
                  sweep=sweep, activations=activations_of(args), progress=progress)
    quick_exit()   # the teardown's collections cost more than the sweep
    _report(ds, cycles)
    print(f"Results in {out}/: bdft.csv, spectra.csv, bdft.nc, summary.json; plots bdft.png and "
          "spectrogram.png; finished units in results.sqlite (a rerun reuses them)")
    return 0


def _model(args):
    """The model options of --reflex-reference, --no-muscles and --muscle-law."""
    from pilotbdft.pilot.assembly import ModelOptions
    reflex = "operating_point" if args.reflex_input == "stretch" else args.reflex_input  # older name
    return ModelOptions(reflex_reference=reflex, muscles=muscles_of(args), muscle_law=args.muscle_law)


def _report(ds, cycles):
    """The trend numbers per setting, and a warning naming unconverged settings."""
    print(f"BDFT for {ds.sizes['setting']} setting(s) x {ds.sizes['frequency']} frequencies.")
    for row in json.loads(ds.attrs["summary"]):
        print(f"  {row['setting']:<22} {_trend_text(row)}")
    bad = [str(s) for s, ok in zip(ds["setting_label"].values, ds["converged"].values.all(axis=1)) if not ok]
    if bad:
        print(f"  warning: some frequencies did not reach steady state in {', '.join(bad)} (red crosses "
              f"in bdft.png; raise --max-cycles, now {cycles}, or --tol)", file=sys.stderr)


def _peak_ratio():
    from pilotbdft.analysis.metrics import PEAK_MAX_RATIO
    return PEAK_MAX_RATIO


def _trend_text(row):
    """Gain peak and low-frequency gain, or why one is not evaluated."""
    if np.isfinite(row["resonance_hz"]):
        text = (f"gain peak {row['peak_gain']:.4f} rad/(m/s^2) at {row['resonance_hz']:.2f} Hz, "
                f"peak/plateau {row['peak_to_plateau']:.2f}")
    else:
        text = ("gain peak not evaluated (largest gain at an end of the grid, or the grid "
                f"too coarse: neighbours more than {_peak_ratio():g}x apart)")
    if np.isfinite(row["low_freq_gain"]):
        text += f", gain at {row['low_freq_hz']:g} Hz {row['low_freq_gain']:.4f}"
    return text


def _linear(args, out, freqs, settings):
    """`pilotbdft bdft --linear`: the linearised BDFT preview of the same settings."""
    from pilotbdft.jobs.linear_bdft import run_linear_bdft
    ds = run_linear_bdft(out, freqs, settings, params=load_params(args), model=_model(args),
                         activations=activations_of(args), progress=progress)
    from pilotbdft.analysis.metrics import interpolated_peak
    for s in ds["setting"].values:
        fp, gp = interpolated_peak(ds["frequency"].values, ds["gain"].sel(setting=s).values)
        peak = (f"gain peak {gp:.4f} rad/(m/s^2) at {fp:.2f} Hz" if np.isfinite(fp) else
                "gain peak not evaluated (at an end of the grid, or the grid too coarse)")
        print(f"  {s:<22} (linear) {peak}")
    print(f"Linear BDFT of {ds.sizes['setting']} setting(s) x {ds.sizes['frequency']} frequencies in {out}/linear_bdft.csv")
    return 0


def register(sub):
    """Add this command's parser."""
    from pilotbdft.vehicle.excitation import axis_names
    from pilotbdft.io.writers import suffixes
    from pilotbdft.physiology import law_names
    b = command(sub, "bdft", run, "lateral BDFT of the pilot (main job)", model_opt, muscles_opt)
    sweep_opts(b)
    b.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    b.add_argument("--max-cycles", default="400", help="cycles per frequency before giving up on a steady state")
    b.add_argument("--no-bare", action="store_true", help="skip the bare-stick sweep")
    b.add_argument("--linear", action="store_true",
                   help="preview: the linearised BDFT at the equilibrium (milliseconds per setting "
                   "once a0 is known), written to OUT/linear_bdft.csv; no sweep")
    b.add_argument("--solver", default="periodic", choices=["periodic", "marching"],
                   help="steady state by harmonic balance (within 1e-4 in gain and 0.01 deg of tight "
                   "marching, docs/periodic.md; flagged frequencies marched) or time marching")
    b.add_argument("--reflex-reference", "--reflex-input", dest="reflex_input",
                   default="operating_point",
                   choices=["operating_point", "reference", "length", "stretch"],
                   help="x in eq. (57): stretch from the held posture (operating_point), from the "
                        "reference posture, or the literal l/l_norm ('length'); "
                        "--reflex-input and 'stretch' (= operating_point) are the older names")
    b.add_argument("--muscle-law", default="chapter", choices=law_names(),
                   help="Hill force law of every muscle (physiology.laws; chapter: eqs. 38-40)")
    b.add_argument("--axis", default="lateral", choices=axis_names(),
                   help="excitation axis of the airframe acceleration (vehicle.excitation)")
    b.add_argument("--export", action="append", default=[], metavar="FILE",
                   help="also write the combined result to FILE, format by suffix "
                        f"({', '.join(suffixes())}); repeatable")
