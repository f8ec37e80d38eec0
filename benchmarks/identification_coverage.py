"""Coverage of the fit's 95 % intervals on truths the project draws itself.

For each seed s (default 0..99): a truth drawn from a wide box, stated here before any
fit, with numpy's default_rng(s):

    kp    ~ uniform(0.2, 1.8)
    alpha ~ log-uniform(0.7, 6.0)

(inside the default search range kp 0-2, alpha 0.5-8), activations a0 = 0.05 for every
muscle, 10 frequencies log-spaced 0.8-8 Hz. The data are the linearised BDFT at the
truth (the fast path: the forward model of the fit is the same linear model, so this
measures the intervals, not model error) with Gaussian noise at the stated default level
(`NoiseModel()`: 5 % s.d. of ln gain, 5 deg s.d. of phase), drawn from the same rng.
The fit is `identify(..., forward="linear")` at its defaults otherwise (4 x 4 start grid,
profile-likelihood intervals). For kp and alpha the benchmark prints how many 95 %
intervals contain the truth, the profile and the Wald ones (from the same fits), with a
95 % Clopper-Pearson interval of the coverage, the date and the commit, and writes
coverage.json and run.json (command, date, commit) to --out.

Every fit is also judged by the stick-alone null model (`analysis.identification.null`,
rule in docs/sensitivity.md section 3): the benchmark counts the seeds whose data it
finds without a pilot ("not identifiable from these data"). On data made by the pilot
model these are false rejections. Two other data sources test the rule on its own
(they need --out):

* `--truth KP,ALPHA`: every seed at that one truth (e.g. a chapter setting, 0.5,1.0);
* `--bare`: the stick alone's linearised BDFT (no pilot) plus the same noise: here every
  rejection is right, and the count is the rule's power.

    python benchmarks/identification_coverage.py [--seeds 100] [--out DIR]
    python benchmarks/identification_coverage.py --truth 0.5,1.0 --seeds 20 --out DIR
    python benchmarks/identification_coverage.py --bare --seeds 20 --out DIR

With PYTHONPATH set, the package on it is used (e.g. `git archive REV pilotbdft` unpacked
in a temporary folder, with PILOTBDFT_COMMIT=REV, so the run is of the commit run.json
names); otherwise the working tree's at HEAD, and run.json lists its uncommitted files.

About 10-30 s per seed on a loaded 2-core machine (~30 linear evaluations each).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if not os.environ.get("PYTHONPATH"):     # else: the package given (e.g. a snapshot of HEAD)
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import pilotbdft  # noqa: E402
from scipy import stats  # noqa: E402

from pilotbdft.analysis.identification.fit import LinearBDFT, NoiseModel, identify  # noqa: E402
from pilotbdft.analysis.identification.measured import Measured  # noqa: E402
from pilotbdft.analysis.identification.null import StickAlone  # noqa: E402
from pilotbdft.pilot.assembly import build_pilot_model  # noqa: E402

KP_BOX, ALPHA_BOX = (0.2, 1.8), (0.7, 6.0)
FREQS = np.geomspace(0.8, 8.0, 10)
A0 = 0.05
DEFAULT_OUT = ROOT / "docs" / "runs" / "identification_coverage"
COMMIT = ""   # the commit of the package run: $PILOTBDFT_COMMIT (a snapshot's), else HEAD at start


def clopper_pearson(k, n, level=0.95):
    """Exact binomial interval of a proportion k / n."""
    a = 1 - level
    low = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    high = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return low, high


def draw(seed, lin, noise, source=None):
    """(truth, measured) of one seed: truth from the box, or `source` = (kp, alpha), or
    a callable giving the complex response (the stick alone; truth (nan, nan))."""
    rng = np.random.default_rng(seed)
    kp = float(rng.uniform(*KP_BOX))
    alpha = float(np.exp(rng.uniform(np.log(ALPHA_BOX[0]), np.log(ALPHA_BOX[1]))))
    if callable(source):
        kp, alpha, G = float("nan"), float("nan"), source(FREQS)
    else:
        kp, alpha = (kp, alpha) if source is None else source
        G, _ = lin(kp, alpha, FREQS)
    g = np.abs(G) * np.exp(noise.gain_sigma * rng.standard_normal(FREQS.size))
    ph = np.degrees(np.angle(G)) + noise.phase_sigma_deg * rng.standard_normal(FREQS.size)
    return (kp, alpha), Measured(FREQS, g, ph, np.array(["synthetic"] * FREQS.size))


def _git(*args):
    r = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    return r.stdout.strip()


def summarise(fits):
    """Coverage per parameter and interval kind, and the null model's rejections, with
    Clopper-Pearson intervals."""
    k = sum(not f["pilot_detected"] for f in fits)
    low, high = clopper_pearson(k, len(fits))
    out = {"no_pilot": {"rejected": k, "seeds": len(fits), "rate": k / len(fits),
                        "binomial_95_low": low, "binomial_95_high": high}}
    for key in ("kp", "alpha"):
        for kind in ("profile", "wald"):
            k = sum(f[f"{key}_{kind}_contains"] for f in fits)
            low, high = clopper_pearson(k, len(fits))
            out[f"{key}_{kind}"] = {"contains": k, "seeds": len(fits), "coverage": k / len(fits),
                                    "binomial_95_low": low, "binomial_95_high": high}
    return out


def _command(a):
    return f"python benchmarks/identification_coverage.py --seeds {a.seeds}" + \
        (f" --first-seed {a.first_seed}" if a.first_seed else "") + \
        (f" --truth {a.truth}" if a.truth else "") + (" --bare" if a.bare else "") + \
        (f" --out {a.out}" if a.out != str(DEFAULT_OUT) else "")


def _source(a, pm):
    """The data source of --truth / --bare (None: the box)."""
    if a.bare:
        return StickAlone(pm.params, "linear")
    if a.truth:
        try:
            kp, alpha = (float(v) for v in a.truth.split(","))
        except ValueError:
            raise SystemExit(f"--truth {a.truth}: need KP,ALPHA") from None
        return kp, alpha
    return None


def _write(a, fits, noise, started):
    """coverage.json and run.json of the seeds done so far; returns the coverage."""
    finished = _dt.datetime.now(_dt.timezone.utc)
    cov = summarise(fits)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"units": {"kp": "1 (reflex gain per unit stretch)", "alpha": "1 (stiffness factor)",
                     "frequency_hz": "Hz", "gain_sigma": "1 (s.d. of ln gain)",
                     "phase_sigma_deg": "deg", "coverage": "1 (fraction of seeds)"},
           "source": "benchmarks/identification_coverage.py (truths and noise drawn by it)",
           "truth_box": {"kp": list(KP_BOX), "alpha_log_uniform": list(ALPHA_BOX)},
           "data": "the stick alone (no pilot)" if a.bare else f"one truth {a.truth}" if a.truth
                   else "truths drawn from truth_box",
           "frequency_hz": FREQS.tolist(), "a0": A0, "seeds_requested": a.seeds,
           "noise": {"gain_sigma": noise.gain_sigma, "phase_sigma_deg": noise.phase_sigma_deg},
           "nominal": 0.95, "coverage": cov, "fits": fits}
    (out / "coverage.json").write_text(json.dumps(doc, indent=1) + "\n")
    here = Path(pilotbdft.__file__).resolve().parents[1] == ROOT
    dirty = _git("diff", "--name-only", "HEAD", "--", "pilotbdft").split() if here else []
    meta = {"command": _command(a), "date_utc": started.strftime("%Y-%m-%d %H:%M"),
            "finished_utc": finished.strftime("%Y-%m-%d %H:%M"),
            "pilotbdft_commit": COMMIT,
            "uncommitted_changes_in_pilotbdft": dirty,
            "code": "the working tree" if here else "a snapshot of pilotbdft/ at pilotbdft_commit "
                    "(git archive, on PYTHONPATH)",
            "python": sys.version.split()[0], "files": ["coverage.json"],
            "note": "written by the benchmark itself (not docs/tables.py --record)"}
    (out / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    return cov


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--truth", help="KP,ALPHA: every seed at this truth (needs --out)")
    ap.add_argument("--bare", action="store_true", help="data: the stick alone (needs --out)")
    a = ap.parse_args(argv)
    if (a.truth or a.bare) and not a.out:
        raise SystemExit("--truth and --bare need --out (the default folder is the box's record)")
    a.out = a.out or str(DEFAULT_OUT)
    started = _dt.datetime.now(_dt.timezone.utc)
    global COMMIT
    COMMIT = os.environ.get("PILOTBDFT_COMMIT") or _git("rev-parse", "HEAD")
    pm = build_pilot_model()
    noise = NoiseModel()
    lin = LinearBDFT(pm, np.full(16, A0))
    fits, t0 = [], time.perf_counter()
    source = _source(a, pm)
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        (kp, alpha), meas = draw(seed, lin, noise, source)
        est = identify(pm, meas, np.full(16, A0), noise=noise, forward="linear", linear=lin)
        row = {"seed": seed, "kp_true": kp, "alpha_true": alpha, "kp": est.kp, "alpha": est.alpha,
               "chi2": est.chi2, "dof": est.dof, "interval_scale": est.interval_scale,
               "pilot_detected": est.stick_alone["pilot_detected"],
               "stick_alone_delta_aic": est.stick_alone["delta_aic"],
               "warnings": est.warnings, "notes": est.notes}
        for key, truth in (("kp", kp), ("alpha", alpha)):
            iv = est.intervals[key]
            row[f"{key}_profile"] = [iv["low"], iv["high"]]
            row[f"{key}_wald"] = [iv["wald_low"], iv["wald_high"]]
            row[f"{key}_profile_contains"] = bool(iv["low"] <= truth <= iv["high"])
            row[f"{key}_wald_contains"] = bool(iv["wald_low"] <= truth <= iv["wald_high"])
        fits.append(row)
        _write(a, fits, noise, started)       # after every seed: a stopped run keeps its seeds
        print(f"seed {seed}: truth ({kp:.3f}, {alpha:.3f}) -> ({est.kp:.3f}, {est.alpha:.3f}); "
              f"kp [{row['kp_profile'][0]:.3f}, {row['kp_profile'][1]:.3f}], alpha "
              f"[{row['alpha_profile'][0]:.3f}, {row['alpha_profile'][1]:.3f}]; stick alone "
              f"delta AIC {row['stick_alone_delta_aic']:.3g}; {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    cov = _write(a, fits, noise, started)
    command = _command(a)
    print(f"{_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC, pilotbdft "
          f"{COMMIT[:10]}: {command}")
    data = "the stick alone (no pilot)" if a.bare else f"truth {a.truth}" if a.truth else \
        f"truths kp ~ U{KP_BOX}, alpha ~ logU{ALPHA_BOX}"
    print(f"{data}; {FREQS.size} frequencies 0.8-8 Hz; "
          f"noise {noise.gain_sigma:g} ln gain, {noise.phase_sigma_deg:g} deg (stated = drawn)")
    r = cov.pop("no_pilot")
    print(f"stick-alone null model: 'not identifiable from these data' in {r['rejected']} / "
          f"{r['seeds']} = {100 * r['rate']:.1f} % (binomial 95 % {100 * r['binomial_95_low']:.1f}-"
          f"{100 * r['binomial_95_high']:.1f} %) of the seeds; "
          + ("right: the data have no pilot" if a.bare else "false rejections: the data have one"))
    for name, c in cov.items():
        if a.bare:
            break
        print(f"{name:14s} {c['contains']:4d} / {c['seeds']} = {100 * c['coverage']:.1f} % "
              f"(binomial 95 % {100 * c['binomial_95_low']:.1f}-{100 * c['binomial_95_high']:.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
