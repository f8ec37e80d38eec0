"""Which data-file numbers drive the BDFT: ranked elasticities and a tornado chart."""
from __future__ import annotations

import numpy as np

from pilotbdft.cli._inputs import at_least
from pilotbdft.cli._common import UserError, checked, command, floats, freqs_of, load_params, model_opt, progress, wrote


def run(args):
    """`pilotbdft sensitivity`: parse, run the job, report the top entries."""
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.jobs.activations import DEFAULT_A0, Activations
    from pilotbdft.jobs.sensitivity import run_sensitivity
    kp, alpha = checked(args.kp, "kp"), checked(args.alpha, "alpha")
    at_least(args.top, "--top", 1, "entries in the tornado chart")
    freqs = freqs_of(args)
    a0 = None if args.optimise_a0 else floats(args.a0 or str(DEFAULT_A0), "a0")   # None: optimised
    if a0 is not None and not all(0 <= v <= 1 for v in a0):
        raise UserError("--a0: activations must lie in [0, 1]")
    params = load_params(args)
    n = len(params.enabled_muscles)
    if a0 is not None and len(a0) not in (1, n):
        raise UserError(f"--a0: need {n} activations (or one for all), got {len(a0)}")
    from pilotbdft.analysis.sensitivity import datafile_entries
    from pilotbdft.pilot.reader import input_data
    with progress(len(datafile_entries(input_data(params))), "data-file entries") as bar:
        ds = run_sensitivity(args.out, params, Setting(kp, alpha=alpha),
                             activations=Activations(a0),
                             freqs=freqs, top=args.top, progress=lambda: bar.update(1))
    print(f"linearised resonance {ds.attrs['resonance_hz']:.3f} Hz, peak gain "
          f"{ds.attrs['peak_gain']:.5f} rad/(m/s^2) (a0 {ds.attrs['a0_origin']})")
    for key in ("e_resonance", "e_peak_gain"):
        v = ds[key].values
        top = np.argsort(-np.abs(v))[:5]
        print(f"  {key}: " + ", ".join(f"{ds['parameter'].values[i]} {v[i]:+.3f}" for i in top))
    return wrote(args.out, ["sensitivity.csv (ranked)", "sensitivity_by_frequency.csv",
                            "sensitivity.nc", "tornado.png"])


def register(sub):
    """Add this command's parser."""
    s = command(sub, "sensitivity", run, "elasticities of BDFT to every data-file number", model_opt)
    s.add_argument("--kp", type=float, default=0.5, help="reflex gain of the setting")
    s.add_argument("--alpha", type=float, default=1.0, help="stiffness-damping factor")
    s.add_argument("--a0", help="fixed activations: one value or a comma list (default 0.05)")
    s.add_argument("--optimise-a0", action="store_true",
                   help="use the optimiser's a0 for the nominal pilot (held fixed)")
    s.add_argument("--freqs", default="0.8:8:20", help="start:stop:count (log) or a list, Hz")
    s.add_argument("--top", type=int, default=15, help="entries in the tornado chart")
    s.add_argument("--out", default="results/sensitivity")
