"""The chapter's section 3.7 findings, decided by data under each reading of the chapter.

A *reading* resolves the chapter's ambiguities one way: what the reflex stretch is
measured from, the normalising length of the Hill law, which joints alpha scales, how the
two terms of J are scaled, and whether the deltoid is modelled. Readings are varied one at
a time around `DEFAULT` (not in combination).

For each reading the numbers come from `setting_numbers` (operating point, cost breakdown,
linearised BDFT: exact for small amplitudes) and `harmonic_numbers` (a nonlinear sweep at
`HARMONIC_FREQ_HZ`, needed for harmonics). Each finding is a `Claim` whose rule and
thresholds were fixed before any result was seen, and whose verdict is computed from the
numbers: "holds", "does not hold" or "not evaluated" (numbers missing or NaN).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pilotbdft.analysis.linear.pilot import UnstableEquilibrium, linear_pilot
from pilotbdft.analysis.metrics import LOW_FREQ_HZ, harmonic_distortion, linear_metrics
from pilotbdft.analysis.operating import operating_point
from pilotbdft.pilot.reader import with_overrides

__all__ = ["Reading", "DEFAULT", "READINGS", "SETTINGS", "HARMONIC_FREQ_HZ", "Claim", "CLAIMS",
           "setting_key", "setting_numbers", "bare_numbers", "linear_numbers", "harmonic_numbers", "verdicts",
           "claims_table", "HOLDS", "FAILS", "NOT_EVALUATED"]

HOLDS, FAILS, NOT_EVALUATED = "holds", "does not hold", "not evaluated"
SETTINGS = ((0.0, 1.0), (1.25, 1.0), (1.25, 5.0))   # (kp, alpha): the chapter's extremes
HARMONIC_FREQ_HZ = 0.8   # the lowest frequency of the chapter's band, below 1 Hz
BAND_HZ = (0.8, 8.0)     # the chapter's excitation band


@dataclass(frozen=True)
class Reading:
    """One way of reading the chapter's ambiguities."""
    reflex: str = "operating_point"          # pilot.assembly.REFLEX_REFERENCES
    normalisation: str = "reference"         # pilot.assembly.NORMALISATIONS
    alpha_joints: tuple = ("shoulder", "wrist")
    cost_scaling: str = "si"                 # analysis.activations.graph.COST_SCALINGS
    deltoid: bool = False

    @property
    def name(self) -> str:
        """'default', or the fields that differ from DEFAULT."""
        diff = [f"{f.name}={_fmt(getattr(self, f.name))}" for f in dataclasses.fields(self)
                if getattr(self, f.name) != getattr(DEFAULT, f.name)]
        return ", ".join(diff) or "default"

    def effective(self, kp, alpha) -> "Reading":
        """The same reading with the choices that cannot matter for (kp, alpha) set to the
        default's: the reflex reference when kp = 0 (l_op then has no effect), the alpha
        joints when alpha = 1. Equal results, shared cache entries."""
        r = self
        if kp == 0:
            r = dataclasses.replace(r, reflex=DEFAULT.reflex)
        if alpha == 1:
            r = dataclasses.replace(r, alpha_joints=DEFAULT.alpha_joints)
        return r

    def params(self, base):
        """The pilot data for this reading (alpha joints, deltoid) from `base`."""
        changes = {}
        if tuple(self.alpha_joints) != tuple(base.alpha_joints):
            changes["alpha_joints"] = list(self.alpha_joints)
        if self.deltoid:
            changes["muscles"] = {k: {"enabled": True} for k in ("DELT1", "DELT2", "DELT3")}
        return with_overrides(base, changes) if changes else base

    def model(self, base, **options):
        """The pilot model of this reading."""
        from pilotbdft.pilot.assembly import build_pilot_model
        return build_pilot_model(self.params(base), normalisation=self.normalisation,
                                 reflex_reference=self.reflex, **options)


def _fmt(v):
    return "+".join(v) if isinstance(v, tuple) else str(v)


DEFAULT = Reading()
READINGS = (DEFAULT, Reading(reflex="reference"), Reading(reflex="length"),
            Reading(normalisation="mobl"), Reading(alpha_joints=("elbow", "wrist")),
            Reading(alpha_joints=("shoulder", "elbow", "wrist")),
            Reading(cost_scaling="normalised"), Reading(deltoid=True))


def setting_key(kp, alpha) -> str:
    """'kp=1.25, alpha=5' style key of a setting."""
    return f"kp={kp:g}, alpha={alpha:g}"


# ----------------------------------------------------------------------------- numbers


def _band_max(lp):
    g, _ = lp.bdft(np.geomspace(*BAND_HZ, 121))
    return float(np.max(g))


def linear_numbers(pm, p, x_start=None) -> dict:
    """The lin_* metrics of the linear pilot at p, all NaN with the reason in `linear_status`
    when its equilibrium is unstable (the rules then read 'not evaluated')."""
    try:
        lp = linear_pilot(pm, p, x_start)
    except UnstableEquilibrium as err:
        nan = {f"lin_{k}": float("nan") for k in ("mode_hz", "mode_damping", "peak_hz", "peak_gain",
                                                  "phase90_hz", "peak_to_plateau", "low_freq_gain",
                                                  "band_max_gain")}
        return {**nan, "lin_low_freq_hz": LOW_FREQ_HZ, "linear_status": f"not evaluated: {err}"}
    lin = {f"lin_{k}": v for k, v in linear_metrics(lp).items()}
    return {**lin, "lin_band_max_gain": _band_max(lp), "linear_status": "evaluated",
            "muscles_on_kink": lp.on_kink}


def setting_numbers(pm, opt, kp, alpha) -> dict:
    """Numbers of one setting: activations (from the optimiser result `opt`), the cost
    breakdown, the operating point and the linearised BDFT metrics there."""
    eq = pm.equations()
    a0 = np.asarray(opt.a0, float)
    op = operating_point(pm, eq.param_vector({"a0": a0, "kp": kp, "alpha": alpha}))
    labels = pm.muscle_labels
    top = [labels[i] for i in np.argsort(a0)[::-1][:3]]
    return {"kp": kp, "alpha": alpha, "a0": a0.tolist(), "labels": labels,
            "sum_a0": float(a0.sum()), "top3": top,
            "share_14_16": _share(a0, labels, ("BRA", "BRD", "PT")),
            "share_active": op.share_active, "equilibrium_max_rate": op.rate,
            **{k: opt.breakdown.get(k, float("nan")) for k in ("J", "J_posture", "J_work",
                                                                "posture_share")},
            **linear_numbers(pm, op.p, op.x)}


def _share(a0, labels, which):
    total = float(np.sum(a0))
    if total <= 0:
        return float("nan")
    return float(sum(a0[labels.index(n)] for n in which if n in labels) / total)


def bare_numbers(bare_pm) -> dict:
    """Linearised metrics of the bare stick at its equilibrium."""
    return linear_numbers(bare_pm, bare_pm.equations().param_vector())


def harmonic_numbers(ds) -> dict:
    """Fundamental gain and harmonic distortion (orders 2, 3; % of the fundamental) at
    each swept frequency of a nonlinear sweep Dataset."""
    out = {}
    for i, f in enumerate(ds["frequency"].values):
        hd = harmonic_distortion(ds["order"].values, ds["spectrum"].values[i], 3)
        out[f"{f:g}"] = {"gain": float(ds["gain"].values[i]), "hd2_pct": hd[2],
                         "hd3_pct": hd[3], "converged": bool(ds["converged"].values[i])}
    return out


# ----------------------------------------------------------------------------- rules


@dataclass(frozen=True)
class Claim:
    """A finding of the chapter, its rule (stated a priori) and its evaluation."""
    key: str
    text: str
    rule: str
    evaluate: object   # numbers -> (holds: bool | None, evidence: dict)


def _get(nums, setting, key):
    try:
        v = nums["settings"][setting_key(*setting)][key]
    except KeyError:
        return float("nan")
    return float(v) if v is not None else float("nan")


def _ratio(a, b):
    return a / b if np.isfinite(a) and np.isfinite(b) and b != 0 else float("nan")


def _pair(nums, settings, key):
    """`key` at two settings and the ratio second / first."""
    a, b = (_get(nums, s, key) for s in settings)
    return a, b, _ratio(b, a)


def _decide(ev, ratios, rule):
    """The rule's verdict on the ratios; None (not evaluated) if any ratio is missing."""
    return (None, ev) if not np.isfinite(ratios).all() else (bool(rule(*ratios)), ev)


def _alpha(nums):
    f1, f5, rf = _pair(nums, ((1.25, 1), (1.25, 5)), "lin_mode_hz")
    g1, g5, rg = _pair(nums, ((1.25, 1), (1.25, 5)), "lin_band_max_gain")
    ev = {"resonance_hz_alpha1": f1, "resonance_hz_alpha5": f5, "peak_alpha1": g1,
          "peak_alpha5": g5, "resonance_ratio": rf, "peak_ratio": rg}
    return _decide(ev, [rf, rg], lambda rf, rg: rf > 1.05 and rg < 0.95)


def _kp_low(nums):
    g0, g1, r = _pair(nums, ((0, 1), (1.25, 1)), "lin_low_freq_gain")
    ev = {"gain_0.8hz_kp0": g0, "gain_0.8hz_kp1.25": g1, "ratio": r}
    h = nums.get("harmonics", {})   # the nonlinear sweep's fundamental, for comparison
    s0, s1 = (float(h.get(setting_key(*s), {}).get(f"{HARMONIC_FREQ_HZ:g}", {}).get("gain", np.nan))
              for s in ((0, 1), (1.25, 1)))
    ev.update({"sweep_gain_0.8hz_kp0": s0, "sweep_gain_0.8hz_kp1.25": s1,
               "sweep_ratio": _ratio(s1, s0)})
    return _decide(ev, [r], lambda r: r > 1.05)


def _kp_shape(nums):
    r0, r1, rr = _pair(nums, ((0, 1), (1.25, 1)), "lin_peak_to_plateau")
    f0, f1, rf = _pair(nums, ((0, 1), (1.25, 1)), "lin_mode_hz")
    ev = {"peak_to_plateau_kp0": r0, "peak_to_plateau_kp1.25": r1, "resonance_hz_kp0": f0,
          "resonance_hz_kp1.25": f1, "p2p_ratio": rr, "resonance_ratio": rf}
    return _decide(ev, [rr, rf], lambda rr, rf: abs(rr - 1) > 0.10 or abs(rf - 1) > 0.05)


def _harmonics(nums):
    h = nums.get("harmonics", {})
    f = f"{HARMONIC_FREQ_HZ:g}"
    get = lambda s, k: float(h.get(setting_key(*s), {}).get(f, {}).get(k, np.nan))
    hd = lambda s: np.nanmax([get(s, "hd2_pct"), get(s, "hd3_pct")]) if np.isfinite(
        [get(s, "hd2_pct"), get(s, "hd3_pct")]).any() else float("nan")
    ev = {"hd_max_pct_kp0_alpha1": hd((0, 1)), "hd_max_pct_kp1.25_alpha1": hd((1.25, 1)),
          "hd_max_pct_kp1.25_alpha5": hd((1.25, 5)), "frequency_hz": HARMONIC_FREQ_HZ}
    k125 = np.nanmax([ev["hd_max_pct_kp1.25_alpha1"], ev["hd_max_pct_kp1.25_alpha5"]]) \
        if np.isfinite([ev["hd_max_pct_kp1.25_alpha1"], ev["hd_max_pct_kp1.25_alpha5"]]).any() else np.nan
    if not (np.isfinite(k125) and np.isfinite(ev["hd_max_pct_kp0_alpha1"])):
        return None, ev
    return bool(k125 >= 5.0 and k125 > ev["hd_max_pct_kp0_alpha1"]), ev


def _pilot_shape(nums):
    b = nums.get("bare", {})
    fb, rb = float(b.get("lin_mode_hz", np.nan)), float(b.get("lin_peak_to_plateau", np.nan))
    ev, oks = {"bare_resonance_hz": fb, "bare_peak_to_plateau": rb}, []
    for s in SETTINGS:
        f, r = _get(nums, s, "lin_mode_hz"), _get(nums, s, "lin_peak_to_plateau")
        ev[f"resonance_hz_{setting_key(*s)}"], ev[f"peak_to_plateau_{setting_key(*s)}"] = f, r
        rf, rr = _ratio(f, fb), _ratio(r, rb)
        if np.isfinite(rf) and np.isfinite(rr):
            oks.append(abs(rf - 1) > 0.10 or abs(rr - 1) > 0.25)
        elif np.isfinite(rf):   # no resonance peak on one side: the shape differs if the other has one
            oks.append(abs(rf - 1) > 0.10 or np.isfinite(r) != np.isfinite(rb))
    if len(oks) < len(SETTINGS):
        return None, ev
    return bool(all(oks)), ev


def _dominant(nums):
    shares = {setting_key(*s): _get(nums, s, "share_14_16") for s in SETTINGS}
    ev = {f"share_14_16_{k}": v for k, v in shares.items()}
    ev.update({f"top3_{setting_key(*s)}": "/".join(nums.get("settings", {}).get(
        setting_key(*s), {}).get("top3", [])) for s in SETTINGS})
    return _decide(ev, list(shares.values()), lambda *shares: min(shares) >= 0.5)


def _growth(nums):
    s0, s1, s2 = (_get(nums, s, "sum_a0") for s in SETTINGS)
    rk, ra = _ratio(s1, s0), _ratio(s2, s1)
    ev = {"sum_a0_kp0_alpha1": s0, "sum_a0_kp1.25_alpha1": s1, "sum_a0_kp1.25_alpha5": s2,
          "kp_ratio": rk, "alpha_ratio": ra}
    return _decide(ev, [rk, ra], lambda rk, ra: rk > 1.05 and ra > 1.05)


CLAIMS = (
    Claim("alpha_resonance", "alpha raises the resonance and lowers the peak",
          "kp=1.25, alpha 1 -> 5: dominant-mode frequency up by more than 5 % and the "
          "largest linearised gain in 0.8-8 Hz down by more than 5 %", _alpha),
    Claim("kp_low_gain", "kp raises the gain below 1 Hz",
          "alpha=1, kp 0 -> 1.25: linearised gain at 0.8 Hz up by more than 5 %", _kp_low),
    Claim("kp_shape", "kp changes the shape near resonance",
          "alpha=1, kp 0 -> 1.25: peak-to-plateau ratio (plateau at 0.8 Hz) changes by more "
          "than 10 % or the dominant-mode frequency by more than 5 %", _kp_shape),
    Claim("kp_harmonics", "harmonics at low frequency for kp = 1.25",
          "nonlinear sweep at 0.8 Hz, 1 m/s^2: largest of harmonic orders 2-3 at kp=1.25 "
          "(alpha 1 or 5) at least 5 % of the fundamental and above that at kp=0", _harmonics),
    Claim("pilot_shape", "the pilot changes the bare stick's shape",
          "for every setting: dominant-mode frequency differs from the bare stick's by more "
          "than 10 % or its peak-to-plateau ratio by more than 25 %", _pilot_shape),
    Claim("muscles_14_16", "muscles 14-16 dominate the activations",
          "BRA+BRD+PT carry at least 50 % of the summed a0 in every setting", _dominant),
    Claim("activation_growth", "activations grow with kp and alpha",
          "summed a0 up by more than 5 % from (kp 0, alpha 1) to (1.25, 1) and from (1.25, 1) "
          "to (1.25, 5)", _growth),
)


def verdicts(reading: str, nums: dict) -> list:
    """One entry per claim: claim, reading, verdict, rule and the numbers behind it."""
    out = []
    for c in CLAIMS:
        ok, ev = c.evaluate(nums)
        verdict = NOT_EVALUATED if ok is None else (HOLDS if ok else FAILS)
        out.append({"claim": c.text, "key": c.key, "reading": reading, "verdict": verdict,
                    "rule": c.rule, "numbers": {k: _plain(v) for k, v in ev.items()}})
    return out


def _plain(v):
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v


def claims_table(entries) -> str:
    """Markdown table: one row per claim, one column per reading."""
    readings = list(dict.fromkeys(e["reading"] for e in entries))
    claims = list(dict.fromkeys(e["claim"] for e in entries))
    cell = {(e["claim"], e["reading"]): e["verdict"] for e in entries}
    lines = ["| finding | " + " | ".join(readings) + " |",
             "|---|" + "---|" * len(readings)]
    for c in claims:
        lines.append(f"| {c} | " + " | ".join(cell.get((c, r), NOT_EVALUATED) for r in readings) + " |")
    return "\n".join(lines) + "\n"

