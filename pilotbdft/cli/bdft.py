"""The main job: lateral BDFT of the default pilot (two settings and the bare stick)."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ._common import UserError, floats, load_params, freqs_of, progress, a0_for, write_netcdf, model_opt, DEFAULT_SETTINGS


def run(args):
    """`pilotbdft bdft`: parse, run the job, report."""
    from ..analysis.plots import bode, spectrogram
    from ..analysis.sweep import Setting, SweepRunner, trend_numbers
    from ..pilot.assembly import build_pilot_model
    freqs = freqs_of(args)
    if args.amplitude <= 0 or not np.isfinite(args.amplitude):
        raise UserError(f"--amplitude must be > 0 m/s^2, got {args.amplitude}")
    if args.kp is None and args.alpha is None:
        settings = DEFAULT_SETTINGS
    else:
        kps = floats(args.kp if args.kp is not None else "0.5", "kp")
        alphas = floats(args.alpha if args.alpha is not None else "1", "alpha")
        settings = [(k, a) for k in kps for a in alphas]
    if any(a <= 0 for _, a in settings):
        raise UserError("--alpha must be > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = load_params(args)
    t_start = time.perf_counter()
    pm = build_pilot_model(params, reflex_input=args.reflex_input)
    runner = SweepRunner(pm, tol=args.tol)
    results, summary = [], []
    for kp, alpha in settings:
        a0, opt = a0_for(pm, args, kp, args.kv, alpha, out)
        s = Setting(kp, args.kv, alpha, args.amplitude, True)
        with progress(len(freqs), s.label) as bar:
            ds = runner.run(s, freqs, a0, out, bar, model_name=str(args.model or "default"))
        results.append(ds)
        summary.append({"setting": s.label, **trend_numbers(ds), "a0": a0.tolist(),
                        "J": opt.J if opt else None})
    if not args.no_bare:
        bare = SweepRunner(build_pilot_model(params, with_pilot=False), tol=args.tol)
        s = Setting(0.0, 0.0, 1.0, args.amplitude, False)
        with progress(len(freqs), s.label) as bar:
            results.append(bare.run(s, freqs, None, out, bar))
        summary.append({"setting": s.label, **trend_numbers(results[-1])})
    bode(results, out / "bdft.png")
    spectrogram([r for r in results if int(r.attrs["pilot"])], out / "spectrogram.png")
    write_netcdf(results, out / "bdft.nc")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    dt = time.perf_counter() - t_start
    print(f"BDFT done in {dt:.1f} s for {len(results)} setting(s) x {len(freqs)} frequencies.")
    for row in summary:
        low = row["low_freq_gain"]
        low_txt = f", mean gain below 1 Hz {low:.4f}" if np.isfinite(low) else ""
        print(f"  {row['setting']:<22} resonance {row['resonance_hz']:.2f} Hz, peak gain "
              f"{row['peak_gain']:.4f} rad/(m/s^2){low_txt}")
    bad = [f"{r.attrs['setting']}" for r in results if not r["converged"].values.all()]
    if bad:
        print(f"  warning: some frequencies did not reach steady state in {', '.join(bad)} "
              "(marked with red crosses; raise --max-cycles)", file=sys.stderr)
    print(f"Results in {out}/: bdft.csv, spectra.csv, bdft.nc, summary.json; plots bdft.png "
          "(Bode, pilot and bare stick) and spectrogram.png")
    return 0


def register(sub):
    """Add this command's parser."""
    b = sub.add_parser("bdft", help="lateral BDFT of the pilot (main job)")
    model_opt(b)
    b.add_argument("--kp", help="reflex gain(s), e.g. 0.5 or 0,0.5,1.25 (default: the chapter's two settings)")
    b.add_argument("--alpha", help="shoulder/wrist stiffness-damping factor(s)")
    b.add_argument("--kv", type=float, default=0.0, help="reflex gain on lengthening speed")
    b.add_argument("--freqs", default="0.8:8:20", help="start:stop:count (log-spaced) or a comma list, Hz")
    b.add_argument("--amplitude", type=float, default=1.0, help="lateral acceleration amplitude, m/s^2")
    b.add_argument("--a0", help="activations: one value, a comma list, or a JSON/CSV file (skips optimisation)")
    b.add_argument("--method", default="gradient", choices=["gradient", "nelder-mead"])
    b.add_argument("--tol", type=float, default=1e-3, help="steady-state tolerance (relative)")
    b.add_argument("--no-bare", action="store_true", help="skip the bare-stick sweep")
    b.add_argument("--reflex-input", default="stretch", choices=["stretch", "length"],
                   help="x in eq. (57): stretch from the reference posture (default) or l/l_norm")
    b.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    b.add_argument("--out", default="results", help="output directory")
    b.set_defaults(fn=run)
