#!/usr/bin/env python3
"""The tables of job results in README.md and docs/*.md, rendered from recorded runs.

A recorded run is a folder docs/runs/NAME/ holding the result files that one stated
command wrote (JSON, and for `sensitivity`, which writes no JSON, its ranked CSV) and a
run.json with the exact command, the date (UTC) and the pilotbdft git commit. A table in
the Markdown sits between two markers,

    <!-- table: NAME -->
    ...
    <!-- /table -->

and is rendered from those files by the function registered for NAME below, followed by
one line naming the recorded run(s), their command and date. Numbers are formatted by
fixed rules (`num`: 4 significant digits), never by hand; a value that the run's JSON
gives as null or NaN is printed "not evaluated".

    python docs/tables.py --write            rewrite every marked table in place
    python docs/tables.py --check [FILE...]   exit 1 naming each table that differs
    python docs/tables.py --record NAME...    rerun the stated command(s) into a temporary
                                              folder and refresh docs/runs/NAME/ (the code:
                                              a snapshot of HEAD, or --commit REV, or
                                              --worktree for the working tree as it is)
    python docs/tables.py --list              the recorded runs and the tables using them

Plain Python (standard library only); --record needs the installed pilotbdft.
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS_DIR = ROOT / "docs" / "runs"
NE = "not evaluated"
# Documents with tables of job results. docs/periodic.md is kept by hand by its owner;
# timing tables belong to benchmarks/ and are not generated.
DOCUMENTS = ("README.md", "docs/claims.md", "docs/linear.md", "docs/rpc.md", "docs/sensitivity.md",
             "docs/population.md", "docs/results.md", "docs/interchange.md", "docs/tasks.md")

# ----------------------------------------------------------------------------- runs

# name -> the command's arguments after `pilotbdft` (without --out) and the files kept.
RUNS = {
    "claims": {"args": ["claims"], "keep": ["claims.json", "claims_numbers.json"]},
    "rpc_grid": {"args": ["rpc", "--kp", "0,0.5,1.25", "--alpha", "1,3,5"],
                 "keep": ["margins.json"]},
    "rpc_describing": {"args": ["rpc", "--describing"], "keep": ["limit_cycles.json"]},
    "rpc_describing_a0": {"args": ["rpc", "--describing", "--a0", "0.02"],
                          "keep": ["limit_cycles.json"]},
    "rpc_describing_small": {"args": ["rpc", "--describing", "--amplitudes", "0.002,0.01,0.05"],
                             "keep": ["limit_cycles.json"]},
    "rpc_describing_kp0": {"args": ["rpc", "--describing", "--kp", "0", "--alpha", "1",
                                    "--amplitudes", "0.01"], "keep": ["limit_cycles.json"]},
    "rpc_closed_loop": {"args": ["rpc", "--describing", "--closed-loop", "--a0", "0.02", "--amplitudes",
                                 "4,8", "--freqs", "1.3:1.7:5", "--gearing", "1.79", "--from-rest", "240"],
                        "keep": ["limit_cycles.json"]},
    "rpc_population": {"args": ["rpc", "--population", "20", "--seed", "0"],
                       "keep": ["population_margins.json"]},
    "linearize_kinked": {"args": ["linearize", "--kp", "1.25", "--alpha", "1", "--a0",
                                  "0,0.047976,0,0,0,0,0,0.052075,0,0,0,0,0,0,0,0.033153"],
                         "keep": ["linearize.json"]},
    "linearize_interior": {"args": ["linearize", "--kp", "1.25", "--alpha", "1", "--a0", "0.05"],
                           "keep": ["linearize.json"]},
    "sensitivity": {"args": ["sensitivity"], "keep": ["sensitivity.csv"]},
    "tasks": {"args": ["tasks"], "keep": ["tasks.json", "tasks.png"]},
    "tasks_population": {"args": ["tasks", "--population", "8", "--seed", "0", "--no-check"],
                         "keep": ["tasks.json"]},
    "sensitivity_optimised": {"args": ["sensitivity", "--optimise-a0"],
                              "keep": ["sensitivity.csv"]},
}


def command_line(name: str) -> str:
    """The stated command of a run, as a user types it."""
    return " ".join(["pilotbdft", *RUNS[name]["args"], "--out", "OUT"])


def _git(*args) -> str:
    r = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"git {' '.join(args)}: {r.stderr.strip()}")
    return r.stdout.strip()


def _uncommitted() -> list:
    """Files under pilotbdft/ that differ from HEAD (modified or untracked)."""
    changed = _git("diff", "--name-only", "HEAD", "--", "pilotbdft").splitlines()
    return sorted(set(changed + _git("ls-files", "--others", "--exclude-standard", "--",
                                     "pilotbdft").splitlines()))


def record(name: str, rev: str | None = "HEAD", log=print) -> Path:
    """Run the stated command of `name` into a temporary folder and replace
    docs/runs/NAME/ by the kept files and a fresh run.json.

    With `rev` (default HEAD) the command runs on a snapshot of the package at that commit
    (`git archive REV pilotbdft`, first on PYTHONPATH), so the run's code is exactly the
    commit that run.json names, whatever is being edited in the working tree; with
    rev=None it runs the working tree as it is and run.json lists the files under
    pilotbdft/ that differ from HEAD."""
    import os
    spec = RUNS[name]
    with tempfile.TemporaryDirectory(prefix=f"pilotbdft-{name}-") as tmp:
        out, env = Path(tmp) / "out", dict(os.environ)
        if rev is not None:
            commit = _git("rev-parse", "--verify", f"{rev}^{{commit}}")
            snap = Path(tmp) / "src"
            snap.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "pilotbdft"],
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", str(snap)], input=archive, check=True)
            env["PYTHONPATH"] = os.pathsep.join([str(snap)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
            dirty = []
        else:
            commit, dirty = _git("rev-parse", "HEAD"), _uncommitted()
        started = _dt.datetime.now(_dt.timezone.utc)
        log(f"[{name}] {command_line(name)} (OUT = {out}; code: "
            + (f"commit {commit[:10]})" if rev is not None else "the working tree)"))
        code = [sys.executable, "-m", "pilotbdft", *spec["args"], "--out", str(out)]
        subprocess.run(code, check=True, stdout=sys.stderr, env=env, cwd=tmp)
        finished = _dt.datetime.now(_dt.timezone.utc)
        version = subprocess.run([sys.executable, "-c", "import pilotbdft; print(pilotbdft.__file__, "
                                  "pilotbdft.__version__)"], capture_output=True, text=True, env=env,
                                 cwd=tmp).stdout.split()
        missing_files = [f for f in spec["keep"] if not (out / f).is_file()]
        if missing_files:
            raise SystemExit(f"[{name}] the command did not write {', '.join(missing_files)}")
        if rev is not None and not version[0].startswith(tmp):
            raise SystemExit(f"[{name}] the snapshot was not the package imported ({version[0]})")
        dest = RUNS_DIR / name
        if dest.exists():
            shutil.rmtree(dest)
        dest.mkdir(parents=True)
        for f in spec["keep"]:
            shutil.copy2(out / f, dest / f)
    meta = {"command": command_line(name),
            "note": "OUT was a temporary folder; only the files listed under 'files' are kept "
                    "(whole, as the command wrote them)",
            "date_utc": started.strftime("%Y-%m-%d %H:%M"),
            "finished_utc": finished.strftime("%Y-%m-%d %H:%M"),
            "pilotbdft_commit": commit,
            "code": "a snapshot of pilotbdft/ at pilotbdft_commit (git archive)" if rev is not None
                    else "the working tree: pilotbdft_commit plus uncommitted_changes_in_pilotbdft",
            "uncommitted_changes_in_pilotbdft": dirty,
            "pilotbdft_version": version[-1] if version else "",
            "python": sys.version.split()[0],
            "recorded_by": f"python docs/tables.py --record {name}" + ("" if rev is not None else " --worktree"),
            "files": spec["keep"]}
    (dest / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    log(f"[{name}] recorded in {dest.relative_to(ROOT)} ({meta['date_utc']} UTC, "
        f"{(finished - started).total_seconds():.0f} s)")
    return dest


class Runs:
    """Loads the recorded runs' files on demand and remembers which runs a table used."""

    def __init__(self, base: Path = RUNS_DIR):
        self.base, self.used = Path(base), []

    def meta(self, name):
        return json.loads((self.base / name / "run.json").read_text())

    def json(self, name, file):
        if name not in self.used:
            self.used.append(name)
        return json.loads((self.base / name / file).read_text())

    def csv(self, name, file):
        if name not in self.used:
            self.used.append(name)
        with (self.base / name / file).open(newline="") as fh:
            return list(csv.DictReader(line for line in fh if not line.startswith("#")))


# ----------------------------------------------------------------------------- formatting


def missing(x) -> bool:
    """True for a value the JSON gives as not available (null, NaN, empty)."""
    if x is None or x == "":
        return True
    try:
        return not math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def num(x, digits: int = 4) -> str:
    """The one number format of the tables: `digits` significant digits (trailing zeros
    kept), scientific notation below 1e-4 or from 1e5 on (Python's 'g' rule with '#'),
    "not evaluated" for a missing value."""
    if missing(x):
        return NE
    x = float(x)
    if x == 0:
        return "0"
    s = f"{x:#.{digits}g}"
    if "e" in s:
        mant, exp = s.split("e")
        return f"{mant.rstrip('.')}e{int(exp)}"
    return s.rstrip(".")


def pct(x) -> str:
    """A fraction (0-1) as a percentage, by `num`."""
    return NE if missing(x) else f"{num(100 * float(x))} %"


def ratio_pct(r) -> str:
    """A ratio new/old as a signed relative change in %, by `num`."""
    return NE if missing(r) else f"{'+' if float(r) >= 1 else ''}{num(100 * (float(r) - 1))} %"


def with_unit(x, unit) -> str:
    return NE if missing(x) else f"{num(x)}{'' if unit == '°' else ' '}{unit}"


def table(header, rows) -> list:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


# ----------------------------------------------------------------------------- tables

TABLES = {}


def registered(name):
    def deco(fn):
        TABLES[name] = fn
        return fn
    return deco


def _claims(runs):
    entries = runs.json("claims", "claims.json")
    if isinstance(entries, dict):   # since issue 29 an object: entries, units, history
        entries = entries["entries"]
    nums = runs.json("claims", "claims_numbers.json")
    return entries, nums


def _ev(entries, key, reading="default"):
    for e in entries:
        if e["key"] == key and e["reading"] == reading:
            return e
    raise KeyError(f"claims.json has no entry {key!r} for reading {reading!r}")


def _mode(s):
    """dominant mode: natural frequency (Hz) and damping ratio."""
    if missing(s.get("lin_mode_hz")):
        return NE
    z = "" if missing(s.get("lin_mode_damping")) else f" (zeta {num(s['lin_mode_damping'])})"
    return f"{num(s['lin_mode_hz'])} Hz{z}"


def _peak(s):
    """gain peak: interpolated maximum of the linearised gain, and where."""
    if missing(s.get("lin_peak_gain")):
        return NE
    return f"{num(s['lin_peak_gain'])} at {num(s['lin_peak_hz'])} Hz"


@registered("claims-summary")
def claims_summary(runs):
    """README: the chapter's findings under the default reading, with their numbers."""
    entries, nums = _claims(runs)
    d = nums["readings"]["default"]
    sett = d["settings"]
    n = {e["key"]: e["numbers"] for e in entries if e["reading"] == "default"}
    a, k, s, h, p, m, g = (n[x] for x in ("alpha_resonance", "kp_low_gain", "kp_shape", "kp_harmonics",
                                         "pilot_shape", "muscles_14_16", "activation_growth"))
    keys = list(sett)
    text = {
        "alpha_resonance": f"kp = 1.25, alpha 1 → 5: dominant mode {num(a['resonance_hz_alpha1'])} → "
                           f"{num(a['resonance_hz_alpha5'])} Hz ({ratio_pct(a['resonance_ratio'])}), largest "
                           f"gain in 0.8–8 Hz {num(a['peak_alpha1'])} → {num(a['peak_alpha5'])} rad/(m/s²) "
                           f"({ratio_pct(a['peak_ratio'])})",
        "kp_low_gain": f"alpha = 1, kp 0 → 1.25: gain at 0.8 Hz {num(k['gain_0.8hz_kp0'])} → "
                       f"{num(k['gain_0.8hz_kp1.25'])} rad/(m/s²) linearised ({ratio_pct(k['ratio'])}); "
                       f"swept {num(k['sweep_gain_0.8hz_kp0'])} → {num(k['sweep_gain_0.8hz_kp1.25'])} "
                       f"({ratio_pct(k['sweep_ratio'])})",
        "kp_shape": f"alpha = 1, kp 0 → 1.25: dominant mode {num(s['resonance_hz_kp0'])} → "
                    f"{num(s['resonance_hz_kp1.25'])} Hz, peak-to-plateau {num(s['peak_to_plateau_kp0'])} → "
                    f"{num(s['peak_to_plateau_kp1.25'])}",
        "kp_harmonics": f"largest of harmonic orders 2–3 at 0.8 Hz, % of the fundamental: "
                        f"{num(h['hd_max_pct_kp0_alpha1'])} at kp = 0, {num(h['hd_max_pct_kp1.25_alpha1'])} "
                        f"at (1.25, 1), {num(h['hd_max_pct_kp1.25_alpha5'])} at (1.25, 5)",
        "pilot_shape": f"bare stick: dominant mode {num(p['bare_resonance_hz'])} Hz, peak-to-plateau "
                       f"{num(p['bare_peak_to_plateau'])}; pilot: dominant mode "
                       + ", ".join(num(p[f'resonance_hz_{x}']) for x in keys) + " Hz",
        "muscles_14_16": "BRA + BRD + PT share of the summed a0: "
                         + ", ".join(pct(m[f"share_14_16_{x}"]) for x in keys)
                         + "; the three largest a0: " + "; ".join(
                             f"{m[f'top3_{x}'].replace('/', ', ') or NE} at ({sett[x]['kp']:g}, {sett[x]['alpha']:g})"
                             for x in keys),
        "activation_growth": "summed a0 " + ", ".join(num(g[f]) for f in (
            "sum_a0_kp0_alpha1", "sum_a0_kp1.25_alpha1", "sum_a0_kp1.25_alpha5")),
    }
    rows = [[e["claim"], e["verdict"], text[e["key"]]] for e in entries if e["reading"] == "default"]
    lines = table(["finding of the chapter (section 3.7)", "verdict",
                   "numbers (default pilot, 1 m/s², settings (kp, alpha) = " + ", ".join(
                       f"({sett[x]['kp']:g}, {sett[x]['alpha']:g})" for x in keys) + ")"], rows)
    return lines


@registered("claims-verdicts")
def claims_verdicts(runs):
    """docs/claims.md: every finding under every reading."""
    entries, _ = _claims(runs)
    readings = list(dict.fromkeys(e["reading"] for e in entries))
    claims = list(dict.fromkeys(e["claim"] for e in entries))
    cell = {(e["claim"], e["reading"]): e["verdict"] for e in entries}
    return table(["finding", *readings], [[c, *(cell.get((c, r), NE) for r in readings)] for c in claims])


def _setting_rows(d, with_bare=True):
    rows = []
    for key, s in d["settings"].items():
        hd = d.get("harmonics", {}).get(key, {}).get("0.8", {})
        n = len(s["labels"])
        active = round(s["share_active"] * n) if not missing(s.get("share_active")) else None
        rows.append([f"{s['kp']:g}, {s['alpha']:g}", num(s["sum_a0"]),
                     NE if active is None else f"{active} of {n}",
                     f"{num(s['J'])} ({pct(s['posture_share'])})", _mode(s), _peak(s),
                     f"{num(s['lin_low_freq_gain'])} / {num(hd.get('gain'))}",
                     num(s["lin_peak_to_plateau"]),
                     f"{num(hd.get('hd2_pct'))} / {num(hd.get('hd3_pct'))} %"])
    if with_bare:
        b = d["bare"]
        rows.append(["bare stick", "-", "-", "-", _mode(b), _peak(b), f"{num(b['lin_low_freq_gain'])} / -",
                     num(b["lin_peak_to_plateau"]), "-"])
    return rows


SETTING_HEADER = ["setting (kp, alpha)", "summed a0", "muscles with 0 < a < 1", "J (posture share)",
                  "dominant mode", "gain peak, at", "gain at 0.8 Hz, linearised / swept",
                  "peak-to-plateau", "HD2 / HD3 at 0.8 Hz"]


@registered("claims-default")
def claims_default(runs):
    """docs/claims.md: the default reading's numbers per setting and the bare stick."""
    _, nums = _claims(runs)
    return table(SETTING_HEADER, _setting_rows(nums["readings"]["default"]))


@registered("claims-readings")
def claims_readings(runs):
    """docs/claims.md: the same numbers for every other reading."""
    _, nums = _claims(runs)
    rows = []
    for name, d in nums["readings"].items():
        if name == "default":
            continue
        rows += [[name, *r] for r in _setting_rows(d, with_bare=False)]
    return table(["reading", *SETTING_HEADER], rows)


@registered("claims-linear-check")
def claims_linear_check(runs):
    """docs/claims.md: the linearised gain against the nonlinear sweep (default reading)."""
    _, nums = _claims(runs)
    rows = [[r["setting"], num(r["frequency_hz"]), num(r["gain_linear_rad_per_mps2"]),
             num(r["gain_sweep_rad_per_mps2"]), ratio_pct(1 + r["relative_difference"])
             if not missing(r["relative_difference"]) else NE] for r in nums["linear_check"]]
    return table(["setting", "frequency [Hz]", "gain, linearised", "gain, swept (fundamental)",
                  "linearised / swept - 1"], rows)


def _margins(runs):
    return runs.json("rpc_grid", "margins.json")


def _setting(doc, kp, alpha):
    for s in doc["settings"]:
        if s["kp"] == kp and s["alpha"] == alpha:
            return s
    raise KeyError(f"margins.json has no setting kp={kp}, alpha={alpha}")


@registered("rpc-margins")
def rpc_margins(runs):
    """docs/rpc.md: the loop's margins at the settings of the chapter and kp = 0."""
    doc = _margins(runs)
    unit = doc["vehicle"]["gearing_unit"]
    rows = []
    for kp, alpha in ((0.0, 1.0), (0.5, 1.0), (1.25, 1.0), (1.25, 5.0)):
        s = _setting(doc, kp, alpha)
        at = lambda pm, f: NE if missing(pm) else f"{with_unit(pm, '°')} at {with_unit(f, 'Hz')}"
        rows.append([f"kp {kp:g}, α {alpha:g}", num(s["gain_margin"]), num(s["critical_gearing"]),
                     with_unit(s["critical_frequency_hz"], "Hz"), num(s["band_gain_margin"]),
                     at(s["phase_margin_all_crossovers_deg"], s["crossover_frequency_hz"]),
                     at(s["band_phase_margin_deg"], s["band_crossover_frequency_hz"]),
                     with_unit(s["band_delay_margin_s"], "s"),
                     with_unit(s["growth_rate_per_s"], "1/s") + (
                         "" if missing(s["least_damped_frequency_hz"])
                         else f" ({num(s['least_damped_frequency_hz'])} Hz)"),
                     str(s["muscles_on_kink"])])
    return table(["setting", "gain margin", f"critical gearing ({unit})", "critical frequency",
                  "band gain margin (0.5–30 Hz)", "phase margin, all crossovers", "band phase margin",
                  "band delay margin", "closed-loop growth rate at nominal (its frequency)",
                  "muscles on the reflex kink"], rows)


@registered("rpc-map")
def rpc_map(runs):
    """docs/rpc.md: the gain margin over (kp, alpha)."""
    doc = _margins(runs)
    kps = sorted({s["kp"] for s in doc["settings"]})
    alphas = sorted({s["alpha"] for s in doc["settings"]})
    rows = [[f"{kp:g}", *(num(_setting(doc, kp, a)["gain_margin"]) for a in alphas)] for kp in kps]
    fc = [s["critical_frequency_hz"] for s in doc["settings"] if not missing(s["critical_frequency_hz"])]
    lines = table(["kp \\ α", *(f"{a:g}" for a in alphas)], rows)
    lines += ["", f"Critical frequency over the grid: {num(min(fc))}–{num(max(fc))} Hz." if fc else
              f"Critical frequency over the grid: {NE}."]
    return lines


def _balance_rows(doc, label):
    lin = doc["linear"]["gain_margin"]
    bal = doc["balance"]
    return bal, [f"k_A, {label} (linear GM {num(lin)})", *(num(b["gearing_factor"]) for b in bal)], \
        [f"balance frequency [Hz], {label}", *(num(b["frequency_hz"]) for b in bal)], \
        [f"stick amplitude [rad], {label}", *(num(b["stick_amplitude_rad"]) for b in bal)]


@registered("rpc-describing")
def rpc_describing(runs):
    """docs/rpc.md: the harmonic balance against amplitude, optimised a0 and a0 = 0.02."""
    opt = runs.json("rpc_describing", "limit_cycles.json")
    fix = runs.json("rpc_describing_a0", "limit_cycles.json")
    bal, *r1 = _balance_rows(opt, "optimised a0")
    _, *r2 = _balance_rows(fix, "a0 = 0.02")
    lines = table(["amplitude A [m/s²]", *(num(b["amplitude_mps2"]) for b in bal)], [*r1, *r2])
    lines.append("")
    for label, doc in (("optimised a0", opt), ("a0 = 0.02", fix)):
        dep = doc.get("departure")
        cyc = []
        for g in doc["gearings"]:
            lc = g["limit_cycles"]
            where = "; ".join(f"A {num(c['amplitude_mps2'])} m/s², stick {num(c['stick_amplitude_rad'])} rad, "
                              f"{num(c['frequency_hz'])} Hz" + ("" if "stable" not in c else
                                                               (", stable" if c["stable"] else ", unstable"))
                              for c in lc) or "none in the swept amplitudes"
            cyc.append(f"gearing factor {num(g['gearing_factor'])}: {where}")
        lines.append(f"Limit cycles, {label}: " + " | ".join(cyc) + ". Departure from the linear margin ("
                     + (f"{dep['rule']}): from A = {num(dep['amplitude_mps2'])} m/s², stick "
                        f"{num(dep['stick_amplitude_rad'])} rad." if dep else "1 % rule): none in the "
                        "swept amplitudes."))
        lines.append("")
    return lines[:-1]


@registered("rpc-describing-small")
def rpc_describing_small(runs):
    """docs/rpc.md: the balance gearing at small amplitude against the linear gain margin."""
    rows = []
    for name, label in (("rpc_describing_small", "kp 0.5, α 1, optimised a0"),
                        ("rpc_describing_kp0", "kp 0, α 1, optimised a0"),
                        ("rpc_describing_a0", "kp 0.5, α 1, a0 = 0.02")):
        doc = runs.json(name, "limit_cycles.json")
        lin = doc["linear"]["gain_margin"]
        for b in doc["balance"]:
            if b["amplitude_mps2"] > 0.05:
                continue
            k = b["gearing_factor"]
            rows.append([label, num(b["amplitude_mps2"]), num(b["stick_amplitude_rad"]), num(k), num(lin),
                         NE if missing(k) or missing(lin) else ratio_pct(k / lin)])
    return table(["setting", "amplitude A [m/s²]", "stick amplitude [rad]", "k_A", "linear gain margin",
                  "k_A / linear - 1"], rows)


@registered("rpc-closed-loop")
def rpc_closed_loop(runs):
    """docs/rpc.md: one limit cycle by the first-harmonic describing function, by harmonic
    balance of the closed loop, and by the coupled time simulation."""
    doc = runs.json("rpc_closed_loop", "limit_cycles.json")
    rows = []
    for g in doc["gearings"]:
        for dfc, c in zip(g["limit_cycles"], g.get("closed_loop", [])):
            rest = c.get("from_rest")
            ref = rest["amplitude_mean_mps2"] if rest else None
            rel = lambda a: NE if ref is None else ratio_pct(a / ref)
            on = c["coupled_check"]
            rows += [
                [f"first harmonic only (gearing ×{num(g['gearing_factor'])})", num(dfc["amplitude_mps2"]),
                 num(dfc["stick_amplitude_rad"]), num(dfc["frequency_hz"]), rel(dfc["amplitude_mps2"])],
                ["harmonic balance of the closed loop", num(c["amplitude_mps2"]),
                 num(c["stick_amplitude_rad"]), num(c["frequency_hz"]), rel(c["amplitude_mps2"])],
                [f"coupled simulation started on that orbit, after {on['periods']} periods",
                 num(on["amplitude_end_mps2"]), "", "", rel(on["amplitude_end_mps2"])],
                [NE if rest is None else f"coupled simulation from rest, last quarter of "
                 f"{num(rest['duration_s'])} s (spread {pct(rest['relative_spread'])})",
                 NE if ref is None else num(ref), "", "", NE if ref is None else "reference"]]
    return table(["method", "lateral specific force A [m/s²]", "stick amplitude [rad]", "frequency [Hz]",
                  "A against the simulation from rest"], rows)


@registered("linear-check")
def linear_check(runs):
    """docs/linear.md: the linear pilot against harmonic balance at a small amplitude."""
    rows = []
    for name, label in (("linearize_kinked", "kp 1.25, α 1, optimised-style a0 (13 at 0)"),
                        ("linearize_interior", "kp 1.25, α 1, a0 = 0.05")):
        doc = runs.json(name, "linearize.json")
        c, kinked = doc["check"], len(doc["linear_pilot"]["muscles_on_kink"])
        for k, f in enumerate(c["frequencies_hz"]):
            rows.append([label, str(kinked), num(f), num(c["gain_linear"][k]),
                         num(c["gain_nonlinear"][k]), ratio_pct(c["gain_relative_difference"][k] + 1),
                         num(c["phase_difference_deg"][k]) + "°"])
        rows.append([label, str(kinked), "verdict", "", "", c["verdict"], c["rule"]])
    return table(["setting", "muscles on the kink", "frequency [Hz]", "linear gain [rad/(m/s²)]",
                  "harmonic balance at 0.1 m/s²", "linear / nonlinear - 1", "phase difference"], rows)


@registered("reflex-by-muscle")
def reflex_by_muscle(runs):
    """docs/linear.md: each muscle's reflex alone, against the pilot without reflex."""
    docs = {name: runs.json(name, "linearize.json")["reflex_by_muscle"]
            for name in ("linearize_interior", "linearize_kinked")}
    freqs = docs["linearize_interior"]["frequencies_hz"]
    rows = []
    for label in docs["linearize_interior"]["muscles"]:
        cells = []
        for doc in docs.values():
            m = doc["muscles"][label]
            cells += [num(m["clip_slope"])] + [ratio_pct(1 + r) for r in m["relative_change"]]
        rows.append([label, *cells])
    for key, label in (("gain_without_reflex", "no reflex [rad/(m/s²)]"),
                       ("gain_with_reflex", "every muscle's reflex [rad/(m/s²)]")):
        rows.append([label, *(c for doc in docs.values() for c in ["", *map(num, doc[key])])])
    head = [f"{f:g} Hz" for f in freqs]
    return table(["muscle", "slope (a0 = 0.05)", *head, "slope (13 at 0)", *head], rows)


@registered("rpc-population")
def rpc_population(runs):
    """docs/rpc.md: the margins over a sampled pilot population."""
    doc = runs.json("rpc_population", "population_margins.json")
    q = doc["quantiles"]
    names = (("gain margin", "gain_margin"), ("critical gearing [{unit}]", "critical_gearing"),
             ("critical frequency [Hz]", "critical_frequency"), ("band gain margin", "band_gain_margin"))
    rows = []
    for label, key in names:
        v = doc[key]
        rows.append([label.format(unit=doc["vehicle"]["gearing_unit"]), *(num(x) for x in v["quantiles"]),
                     num(v["min"]), num(v["max"])])
    lines = table(["", *(f"{100 * x:g} %" for x in q), "min", "max"], rows)   # labels, not results
    u, bu, nom = doc["unstable"], doc["band_unstable"], doc["nominal"]

    def frac(f):
        conf = f.get("confidence", 0.95)
        return (f"{f['unstable']} of {f['n']} ({pct(f['fraction'])}; {100 * conf:g} % interval "
                f"{pct(f['ci_low'])} to {pct(f['ci_high'])})")
    median = doc["gain_margin"]["quantiles"][q.index(0.5)] if 0.5 in q else None
    lines += ["", f"Unstable at the nominal gearing: {frac(u)}; in the 0.5–30 Hz band: {frac(bu)}. "
              f"Pilots evaluated: {doc['n_evaluated']} of {doc['n_pilots']}. The base pilot's own gain "
              f"margin: {num(nom.get('gain_margin'))} (the population's median: {num(median)})."]
    return lines


def _sens(runs, name, by, n=10):
    rows = runs.csv(name, "sensitivity.csv")
    rows.sort(key=lambda r: -abs(float(r[by])) if not missing(r[by]) else 0)
    return [[r["parameter"], r["source"], _signed(r["e_resonance"]),
             _signed(r["e_peak_gain"])] for r in rows[:n]]


def _signed(x):
    return NE if missing(x) else (("+" if float(x) > 0 else "") + num(x))


SENS_HEADER = ["data-file entry", "source", "e_resonance", "e_peak_gain"]


@registered("sensitivity-resonance")
def sensitivity_resonance(runs):
    """docs/sensitivity.md: top 10 by |elasticity of the resonance| (a0 = 0.05 fixed)."""
    return table(SENS_HEADER, _sens(runs, "sensitivity", "e_resonance"))


@registered("sensitivity-peak")
def sensitivity_peak(runs):
    """docs/sensitivity.md: top 10 by |elasticity of the peak gain| (a0 = 0.05 fixed)."""
    return table(SENS_HEADER, _sens(runs, "sensitivity", "e_peak_gain"))


@registered("sensitivity-optimised")
def sensitivity_optimised(runs):
    """docs/sensitivity.md: top 10 by |elasticity of the peak gain|, optimised a0 held fixed."""
    return table(SENS_HEADER, _sens(runs, "sensitivity_optimised", "e_peak_gain"))


TASK_NAMES = (("position", "PT"), ("force", "FT"), ("relax", "RT"))


@registered("tasks-parameters")
def tasks_parameters(runs):
    """docs/tasks.md: each task's parameters, cost terms, and the checks of its optimum."""
    doc = runs.json("tasks", "tasks.json")
    rows = []
    for key, short in TASK_NAMES:
        t = doc["tasks"][key]
        p, st, hb = t["parameters"], t["stationarity"], t.get("harmonic_balance_check", {})
        rows.append([short, num(p["kp"]), st["kp"]["where"], num(p["kv"]), st["kv"]["where"],
                     num(p["c"]), num(t["stick_angle_variance_rad2"]),
                     num(t["grip_force_variance_N2"]), num(t["cost_terms"]["effort"]),
                     num(t["cost"]), hb.get("verdict", NE) + (
                         f" ({pct(hb['max_gain_relative_difference'])})" if "verdict" in hb else "")])
    return table(["task", "kp", "kp at", "kv", "kv at", "c", "E[stick²] [rad²]", "E[F²] [N²]",
                  "effort E[Σa²]", "cost J", "harmonic balance (largest gain difference)"], rows)


@registered("tasks-verdicts")
def tasks_verdicts(runs):
    """docs/tasks.md: the verdicts with the numbers their rules compared."""
    doc = runs.json("tasks", "tasks.json")
    units = ("peak frequency [Hz]", "peak gain [rad/(m/s²)]", "mean log10 of the admittance gain [rad/N]")
    rows = []
    for v, unit in zip(doc["verdicts"], units):
        nums = next(val for k, val in v["numbers"].items() if isinstance(val, dict))
        rows.append([v["claim"], v["verdict"], unit, *(num(nums.get(k)) for k, _ in TASK_NAMES)])
    return table(["claim", "verdict", "compared", "PT", "FT", "RT"], rows)


@registered("tasks-weight")
def tasks_weight(runs):
    """docs/tasks.md: the optimum and the verdicts when the effort weight moves 10x."""
    doc = runs.json("tasks", "tasks.json")
    base = {"weight_factor": 1.0, "effort_weight": doc["setup"]["effort_weight"],
            "parameters": {k: doc["tasks"][k]["parameters"] for k, _ in TASK_NAMES},
            "verdicts": [v["verdict"] for v in doc["verdicts"]]}
    rows = []
    for s in sorted([base, *doc["effort_weight_sensitivity"]], key=lambda s: s["effort_weight"]):
        cells = [f"{num(s['parameters'][k]['kp'])} / {num(s['parameters'][k]['kv'])} / "
                 f"{num(s['parameters'][k]['c'])}" for k, _ in TASK_NAMES]
        rows.append([num(s["effort_weight"]), *cells, ", ".join(v.split(":")[0] for v in s["verdicts"])])
    return table(["w", "PT kp / kv / c", "FT kp / kv / c", "RT kp / kv / c", "verdicts (a), (b), (c)"],
                 rows)


@registered("tasks-population")
def tasks_population(runs):
    """docs/tasks.md: per task, the BDFT envelope's peak and the smallest PAO gain margin
    over the sampled pilots; the design margin."""
    pop = runs.json("tasks_population", "tasks.json")["population"]
    dm, rows = pop["design_margin"], []
    for key, short in TASK_NAMES:
        env = pop["envelope_bdft_gain_rad_per_mps2"].get(key)
        m = dm.get("per_task", {}).get(key, {})
        rows.append([short, num(max(env["min"])) if env else NE, num(max(env["q50"])) if env else NE,
                     num(max(env["max"])) if env else NE, num(m.get("gain_margin")),
                     str(m.get("pilot", NE)),
                     str(sum(f["task"] == key for f in pop["failed"]))])
    rows.append(["design", "", "", "", num(dm.get("gain_margin")),
                 f"{dm.get('task', NE)}, pilot {dm.get('pilot', NE)}", ""])
    return table(["task", "peak of the min BDFT gain [rad/(m/s²)]", "peak of the median",
                  "peak of the max",
                  "smallest gain margin", "set by pilot", "pilots refused (unstable)"], rows)


@registered("identification-coverage")
def identification_coverage(runs):
    """docs/sensitivity.md: coverage of the fit's nominal 95 % intervals over the seeds of
    benchmarks/identification_coverage.py, with Clopper-Pearson 95 % intervals."""
    d = runs.json("identification_coverage", "coverage.json")
    kinds = {"profile": "profile likelihood (default)", "wald": "Wald (quadratic)"}
    rows = []
    for key in ("kp", "alpha"):
        for kind, label in kinds.items():
            c = d["coverage"][f"{key}_{kind}"]
            rows.append([key, label, f"{c['contains']} / {c['seeds']}", pct(c["coverage"]),
                         f"{pct(c['binomial_95_low'])} – {pct(c['binomial_95_high'])}"])
    return table(["parameter", "95 % interval", "containing the truth", "coverage",
                  "binomial 95 % interval of the coverage"], rows)


# ----------------------------------------------------------------------------- documents

MARK = re.compile(r"^<!-- table: (?P<name>[\w.-]+) -->\n(?P<body>.*?)^<!-- /table -->$", re.M | re.S)


def render(name: str, base: Path = RUNS_DIR) -> str:
    """The body between the markers of table `name`: the table and one line naming the
    recorded run(s) it came from."""
    runs = Runs(base)
    lines = TABLES[name](runs)
    src = "; ".join(f"`{runs.meta(r)['command']}`, {runs.meta(r)['date_utc']} UTC, pilotbdft "
                    f"{runs.meta(r)['pilotbdft_commit'][:10]}"
                    + (" with uncommitted changes" if runs.meta(r)["uncommitted_changes_in_pilotbdft"] else "")
                    + f" ([docs/runs/{r}](" + _rel(r) + "))" for r in runs.used)
    return "\n".join(lines) + f"\n\n*Generated by `python docs/tables.py` from the recorded run{'s' if len(runs.used) > 1 else ''}: {src}.*\n"


def _rel(run):
    return f"runs/{run}/run.json"   # links are relative to docs/; README's are fixed in `_links`


def _links(doc: str, text: str) -> str:
    return text.replace("](runs/", "](docs/runs/") if doc == "README.md" else text


def rendered(doc: str, text: str, base: Path = RUNS_DIR) -> tuple:
    """(text with every marked table re-rendered, [(name, differs)])."""
    found = []

    def sub(m):
        name = m["name"]
        if name not in TABLES:
            raise SystemExit(f"{doc}: unknown table '{name}' (known: {', '.join(TABLES)})")
        body = _links(doc, render(name, base))
        found.append((name, body != m["body"]))
        return f"<!-- table: {name} -->\n{body}<!-- /table -->"
    new = MARK.sub(sub, text)
    opened = len(re.findall(r"^<!-- table: ", text, re.M))
    if opened != len(found):
        raise SystemExit(f"{doc}: {opened} table markers but {len(found)} closed by '<!-- /table -->'")
    return new, found


def check(paths=None, base: Path = RUNS_DIR) -> list:
    """[(document, table)] of every marked table that differs from its rendering; with no
    `paths`, also every registered table that no document uses."""
    bad, seen = [], set()
    for p in (paths or [ROOT / d for d in DOCUMENTS]):
        p = Path(p)
        doc = p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else p.name
        _, found = rendered(doc, p.read_text(), base)
        bad += [(str(p), name) for name, differs in found if differs]
        seen.update(name for name, _ in found)
    if paths is None:
        bad += [("(no document)", name) for name in TABLES if name not in seen]
    return bad


def write(base: Path = RUNS_DIR) -> list:
    changed = []
    for d in DOCUMENTS:
        p = ROOT / d
        text = p.read_text()
        new, found = rendered(d, text, base)
        if new != text:
            p.write_text(new)
            changed += [f"{d}: {name}" for name, differs in found if differs]
    return changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="rewrite every marked table in place")
    g.add_argument("--check", nargs="*", metavar="FILE",
                   help="exit 1 if a marked table differs from its rendering (default: every document)")
    g.add_argument("--record", nargs="+", metavar="NAME", choices=list(RUNS),
                   help="rerun the stated command(s) and refresh docs/runs/NAME/ (then run --write)")
    g.add_argument("--list", action="store_true", help="recorded runs and the tables using them")
    ap.add_argument("--commit", default="HEAD", help="--record: run the package as of this commit "
                    "(a git archive snapshot; default HEAD)")
    ap.add_argument("--worktree", action="store_true",
                    help="--record: run the working tree's package instead (run.json lists its changes)")
    a = ap.parse_args(argv)
    if a.record:
        for name in a.record:
            record(name, rev=None if a.worktree else a.commit)
        print("now: python docs/tables.py --write", file=sys.stderr)
        return 0
    if a.list:
        for name in RUNS:
            users = []
            for t, fn in TABLES.items():
                r = Runs()
                try:
                    fn(r)
                except (OSError, KeyError):
                    pass
                if name in r.used:
                    users.append(t)
            print(f"{name}: `{command_line(name)}` -> {', '.join(users) or '(no table)'}")
        return 0
    if a.write:
        for c in write():
            print(f"rewrote {c}")
        return 0
    bad = check([Path(p).resolve() for p in a.check] or None)
    for doc, name in bad:
        print(f"{doc}: table '{name}' differs from its rendering (python docs/tables.py --write)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
