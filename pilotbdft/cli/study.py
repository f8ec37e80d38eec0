"""BDFT over a grid of (kp, alpha): netCDF, overlaid Bode, trends."""
from __future__ import annotations

from pathlib import Path

from ._common import UserError, floats, freqs_of, model_opt, progress, runner_and_a0, write_netcdf


def run(args):
    """`pilotbdft study`: parse, run the job, report."""
    from ..analysis.plots import bode
    from ..analysis.study import run_study
    freqs = freqs_of(args)
    kps, alphas = floats(args.kp, "kp"), floats(args.alpha, "alpha")
    if any(a <= 0 for a in alphas):
        raise UserError("--alpha must be > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pm, runner, a0_of = runner_and_a0(args, out)
    settings = [(k, a, args.kv, args.amplitude) for k in kps for a in alphas]
    with progress(len(settings) * len(freqs), "study") as bar:
        combined, results, trends = run_study(runner, settings, freqs, a0_of, out, bar)
    write_netcdf(results, out / "study.nc")
    bode(results, out / "study_bode.png", title="BDFT over (kp, alpha)")
    with (out / "trends.csv").open("w") as fh:
        fh.write("setting,kp,alpha,kv,resonance_hz,peak_gain_rad_per_mps2,low_freq_gain_rad_per_mps2\n")
        for t in trends:
            fh.write(f"\"{t['setting']}\",{t['kp']},{t['alpha']},{t['kv']},{t['resonance_hz']:.6g},"
                     f"{t['peak_gain']:.6g},{t['low_freq_gain']:.6g}\n")
    print(f"{'setting':<24} {'resonance [Hz]':>14} {'peak gain':>10} {'gain < 1 Hz':>11}")
    for t in trends:
        print(f"{t['setting']:<24} {t['resonance_hz']:>14.2f} {t['peak_gain']:>10.4f} {t['low_freq_gain']:>11.4f}")
    print(f"wrote study.nc, trends.csv, study_bode.png, bdft.csv in {out}/")
    return 0


def register(sub):
    """Add this command's parser."""
    st = sub.add_parser("study", help="BDFT for every (kp, alpha): netCDF, overlaid Bode, trends")
    model_opt(st)
    st.add_argument("--kp", default="0,0.5,1.25")
    st.add_argument("--alpha", default="1,5")
    st.add_argument("--kv", type=float, default=0.0)
    st.add_argument("--amplitude", type=float, default=1.0)
    st.add_argument("--freqs", default="0.8:8:20")
    st.add_argument("--a0", help="fixed activations instead of the optimiser")
    st.add_argument("--cache", help="activation cache directory (default OUT/cache)")
    st.add_argument("--out", default="results/study")
    st.set_defaults(fn=run)
