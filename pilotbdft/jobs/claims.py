"""The claims job: every reading of the chapter, every finding, verdicts from data.

For each reading (analysis.claims.READINGS, varied one at a time around the default) it
optimises a0 for the settings (analysis.claims.SETTINGS), linearises at each operating
point, and runs one nonlinear sweep at the harmonic frequency per setting. Results are
committed to the result store (io.store, through `_cached` and
jobs.activations.cached_activations), so a rerun or an interrupted run continues where
it stopped. Writes
`claims.json` (entries: claim, reading, verdict, rule, numbers), `claims.csv` (the same,
numbers flattened with units in the key names), `claims.md` (table) and
`claims_numbers.json` (every number per reading and setting).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pilotbdft.io.provenance import recorded
from pilotbdft._code import source_hash
from pilotbdft.analysis import claims as C
from pilotbdft.analysis.linear.check import CHECK_FREQS_HZ
from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
from pilotbdft.io.store import inputs_hash
from pilotbdft.jobs._base import model_identity, no_progress, open_store
from pilotbdft.jobs.activations import cached_activations

__all__ = ["run_claims", "claims_numbers", "check_linear_against_sweep", "write_claims",
           "claims_markdown"]


def _cached(store, kind: str, inputs: dict, compute):
    """compute()'s JSON-able result, committed to the result store under a hash of
    `inputs` (the one small function all of this job's caching goes through)."""
    key = inputs_hash(kind=f"claims-{kind}", code=source_hash(__name__), **inputs)
    hit = store.get(key)
    if hit is not None:
        return hit.record
    value = json.loads(json.dumps(compute(), default=_plain))
    store.put(key, value, kind=f"claims-{kind}")
    return value


def _plain(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def _sweep(pm, store, kp, alpha, a0, freqs, amplitude=1.0):
    inputs = {"model": model_identity(pm), "kp": kp, "alpha": alpha,
              "a0": [float(v) for v in a0], "freqs": [float(f) for f in freqs],
              "amplitude": amplitude}

    def compute():
        ds = SweepRunner(pm).run(Setting(kp, 0.0, alpha, amplitude), freqs, a0)
        return C.harmonic_numbers(ds)
    return _cached(store, "sweep", inputs, compute)


def claims_numbers(reading, base, bare, store, log=print, harmonics=True,
                   progress=no_progress) -> dict:
    """All numbers of one reading: per setting, the bare stick, and the harmonic sweeps."""
    nums = {"reading": reading.name, "cost_scaling": reading.cost_scaling, "settings": {},
            "harmonics": {}, "bare": bare}
    models = {}
    for kp, alpha in C.SETTINGS:
        key = C.setting_key(kp, alpha)
        eff = reading.effective(kp, alpha)
        pm = models.get(eff) or models.setdefault(eff, eff.model(base))
        log(f"[{reading.name}] {key}: activations ...")
        scaling = {} if reading.cost_scaling == "si" else {"cost_scaling": reading.cost_scaling}
        opt = cached_activations(pm, store, progress, kp=kp, kv=0.0, alpha=alpha,
                                 method="gradient", **scaling)   # shared with other jobs
        nums["settings"][key] = _cached(store, "setting", {
            "model": model_identity(pm), "a0": [float(v) for v in opt.a0], "kp": kp,
            "alpha": alpha, "breakdown": opt.breakdown},
            lambda: C.setting_numbers(pm, opt, kp, alpha))
        if harmonics:
            log(f"[{reading.name}] {key}: nonlinear sweep at {C.HARMONIC_FREQ_HZ:g} Hz ...")
            nums["harmonics"][key] = _sweep(pm, store, kp, alpha, opt.a0, [C.HARMONIC_FREQ_HZ])
    return nums


def check_linear_against_sweep(reading, base, nums, store, freqs=CHECK_FREQS_HZ) -> list:
    """Linearised gain against the nonlinear sweep's fundamental, per setting and
    frequency (the linear frequency response is what the gain/resonance rules use)."""
    from pilotbdft.analysis.linear.pilot import UnstableEquilibrium, linear_pilot
    rows = []
    for kp, alpha in C.SETTINGS:
        key = C.setting_key(kp, alpha)
        pm = reading.effective(kp, alpha).model(base)
        eq = pm.equations()
        a0 = nums["settings"][key]["a0"]
        swept = _sweep(pm, store, kp, alpha, a0, list(freqs))
        try:
            g_lin, _ = linear_pilot(pm, eq.param_vector({"a0": a0, "kp": kp, "alpha": alpha})).bdft(freqs)
        except UnstableEquilibrium:
            g_lin = np.full(len(freqs), np.nan)
        for f, gl in zip(freqs, g_lin):
            gs = swept[f"{f:g}"]["gain"]
            rows.append({"setting": key, "frequency_hz": f, "gain_linear_rad_per_mps2": float(gl),
                         "gain_sweep_rad_per_mps2": gs, "relative_difference": gl / gs - 1})
    return rows


def _flat(entry) -> dict:
    row = {k: entry[k] for k in ("claim", "key", "reading", "verdict", "rule")}
    row["numbers"] = json.dumps(entry["numbers"], sort_keys=True)
    return row


@recorded("run_claims")
def run_claims(out, params=None, readings=None, log=print, harmonics=True,
               check_linear=True, store=None, progress=no_progress) -> list:
    """Run the claims study: every reading of the chapter, its findings' verdicts.

    Writes claims.json, claims.csv, claims.md and claims_numbers.json in `out`.

    Parameters
    ----------
    out : str or Path
        The output folder.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    readings : sequence of Reading, optional
        The readings (default `analysis.claims.READINGS`: one at a time around the
        default).
    log : callable
        Called with a line of progress text.
    harmonics : bool
        Run the nonlinear sweep at the harmonic frequency per setting (else the
        harmonics finding is not evaluated).
    check_linear : bool
        Compare the default reading's linearised gain with nonlinear sweeps.
    store : Store, optional
        The result store finished units go to (default: the one in `out`).
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).

    Returns
    -------
    list of dict
        The verdict entries (claim, key, reading, verdict, rule, numbers).

    Examples
    --------
    Three activation optimisations per reading (minutes), so not run here:

    >>> import tempfile
    >>> from pilotbdft.analysis import claims
    >>> entries = run_claims(tempfile.mkdtemp(), readings=[claims.DEFAULT],
    ...                      harmonics=False, check_linear=False)  # doctest: +SKIP
    """
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = open_store(out) if store is None else store
    base = params if params is not None else load_pilot()
    readings = C.READINGS if readings is None else readings
    bare_pm = build_pilot_model(base, with_pilot=False)
    bare = _cached(store, "bare", {"model": model_identity(bare_pm)},
                   lambda: C.bare_numbers(bare_pm))
    entries, all_nums = [], {}
    for r in readings:
        nums = claims_numbers(r, base, bare, store, log, harmonics, progress)
        all_nums[r.name] = nums
        entries += C.verdicts(r.name, nums)
    check = []
    if check_linear and any(r == C.DEFAULT for r in readings):
        log("[default] linearised BDFT against nonlinear sweeps ...")
        check = check_linear_against_sweep(C.DEFAULT, base, all_nums["default"], store)
    write_claims(out, entries, all_nums, check)
    return entries


def write_claims(out, entries, all_nums, check=()) -> None:
    """Write claims.json, claims_numbers.json, claims.csv and claims.md into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from pilotbdft.io.files import atomic_path, atomic_text, write_json
    plain = lambda obj: json.loads(json.dumps(obj, default=_plain))   # noqa: E731
    entries = plain(entries)
    # objects (so they carry history and inputs hash, io.provenance); strict: NaN as null
    write_json(out / "claims.json", {"entries": entries, "units": _entry_units(entries)})
    write_json(out / "claims_numbers.json", {
        "readings": {name: _named_numbers(nums) for name, nums in plain(all_nums).items()},
        "linear_check": plain(list(check)),
        "units": {"gain_linear_rad_per_mps2": "rad/(m/s^2)",
                  "gain_sweep_rad_per_mps2": "rad/(m/s^2)", "relative_difference": "1"}})
    with atomic_path(out / "claims.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["claim", "key", "reading", "verdict", "rule", "numbers"])
        w.writeheader()
        w.writerows(_flat(e) for e in entries)
    atomic_text(out / "claims.md", claims_markdown(entries, all_nums, check))


# the unit of every number of a reading (claims_numbers.json), J's by the cost scaling
_NUMBER_UNITS = {"kp": "1", "alpha": "1", "a0": "1", "sum_a0": "1", "share_14_16": "1",
                 "share_active": "1", "posture_share": "1", "lin_mode_damping": "1",
                 "lin_peak_gain": "rad/(m/s^2)", "lin_low_freq_gain": "rad/(m/s^2)",
                 "lin_band_max_gain": "rad/(m/s^2)", "lin_peak_to_plateau": "1",
                 "gain": "rad/(m/s^2)", "hd2_pct": "%", "hd3_pct": "%",
                 # assumption: as in bdft.nc, a largest rate over states of several units
                 "equilibrium_max_rate": "1"}


def _named_numbers(nums: dict) -> dict:
    """A reading's numbers as written: a0 keyed by muscle label, and their units."""
    from pilotbdft.io.units import COST_UNITS
    settings = {}
    for key, s in nums["settings"].items():
        s = dict(s)
        if isinstance(s.get("a0"), list) and len(s.get("labels") or ()) == len(s["a0"]):
            s["a0"] = dict(zip(s["labels"], s["a0"]))
        settings[key] = s
    cost = COST_UNITS[nums.get("cost_scaling", "si")]
    return {**nums, "settings": settings,
            "units": {**_NUMBER_UNITS, "J": cost, "J_posture": cost, "J_work": cost}}


def _entry_unit(name: str):
    """The unit of a number of a verdict entry, by its name (analysis.claims.verdicts)."""
    if "ratio" in name or name.startswith(("share_", "sum_a0")) or "plateau" in name:
        return "1"
    if "_pct" in name:
        return "%"
    if "resonance_hz" in name or name == "frequency_hz":
        return "Hz"
    if "gain_" in name or name.startswith("peak_"):
        return "rad/(m/s^2)"
    return None


def _entry_units(entries) -> dict:
    """The units of the numbers of the verdict entries (claims.json's ``units``)."""
    names = {k for e in entries for k, v in e["numbers"].items() if not isinstance(v, str)}
    return {k: _entry_unit(k) for k in sorted(names) if _entry_unit(k) is not None}


def claims_markdown(entries, all_nums, check) -> str:
    """The claims table, the rules, and the operating-point and cost numbers per reading."""
    L = ["# The chapter's findings under each reading", "",
         "Readings vary one choice at a time around the default (see docs/claims.md). "
         "Verdicts are computed by the rules below from the numbers in claims.json.", "",
         C.claims_table(entries), "## Rules (fixed before the results)", ""]
    L += [f"- **{c.text}**: {c.rule}." for c in C.CLAIMS]
    L += ["", "## Operating point and cost per reading and setting", "",
          "| reading | setting | muscles with 0 < a < 1 | summed a0 | J | posture share of J | "
          "gain at 0.8 Hz | dominant mode [Hz] | peak-to-plateau |", "|---|---|---|---|---|---|---|---|---|"]
    for name, nums in all_nums.items():
        for key, s in nums["settings"].items():
            v = {k: float("nan") if s.get(k) is None else s[k] for k in (   # null: not evaluated
                "share_active", "sum_a0", "J", "posture_share", "lin_low_freq_gain",
                "lin_mode_hz", "lin_peak_to_plateau")}
            L.append(f"| {name} | {key} | {100 * v['share_active']:.0f} % | {v['sum_a0']:.3f} | "
                     f"{v['J']:.4g} | {100 * v['posture_share']:.1f} % | {v['lin_low_freq_gain']:.4f} | "
                     f"{v['lin_mode_hz']:.2f} | {v['lin_peak_to_plateau']:.2f} |")
    if check:
        L += ["", "## Linearised gain against the nonlinear sweep (default reading, 1 m/s^2)", "",
              "| setting | f [Hz] | linear | sweep | difference |", "|---|---|---|---|---|"]
        L += [f"| {r['setting']} | {r['frequency_hz']:g} | {r['gain_linear_rad_per_mps2']:.5f} | "
              f"{r['gain_sweep_rad_per_mps2']:.5f} | {100 * r['relative_difference']:+.2f} % |"
              for r in check]
    return "\n".join(L) + "\n"
