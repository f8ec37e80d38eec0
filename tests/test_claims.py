"""The claims study: verdicts follow their stated rules, are written faithfully, and can be
re-derived from the written numbers alone.

The fast tests feed the rules numbers built here; the slow one runs the default reading
end to end and re-derives two verdicts from claims.csv without the library's rules.
"""
from __future__ import annotations

import csv
import json

import pytest

from pilotbdft.analysis import claims as C
from pilotbdft.jobs.claims import run_claims, write_claims


def _setting(mode_hz, band_max, low, p2p, sum_a0, share_14_16):
    return {"lin_mode_hz": mode_hz, "lin_band_max_gain": band_max, "lin_low_freq_gain": low,
            "lin_peak_to_plateau": p2p, "sum_a0": sum_a0, "share_14_16": share_14_16,
            "top3": ["BRA", "BRD", "PT"]}


def _numbers():
    k = C.setting_key
    return {"settings": {k(0, 1): _setting(2.0, 0.030, 0.018, 1.8, 0.10, 0.2),
                         k(1.25, 1): _setting(2.3, 0.028, 0.014, 2.1, 0.12, 0.6),
                         k(1.25, 5): _setting(3.2, 0.008, 0.007, 1.2, 0.20, 0.7)},
            "harmonics": {k(0, 1): {"0.8": {"hd2_pct": 0.1, "hd3_pct": 0.05}},
                          k(1.25, 1): {"0.8": {"hd2_pct": 6.0, "hd3_pct": 1.0}},
                          k(1.25, 5): {"0.8": {"hd2_pct": 2.0, "hd3_pct": 0.5}}},
            "bare": {"lin_mode_hz": 1.0, "lin_peak_to_plateau": 5.0}}


def test_rules_on_known_numbers():
    """Numbers built so that each rule's outcome is known by hand."""
    v = {e["key"]: e["verdict"] for e in C.verdicts("test", _numbers())}
    assert v["alpha_resonance"] == C.HOLDS          # 2.3 -> 3.2 Hz, 0.028 -> 0.008
    assert v["kp_low_gain"] == C.FAILS              # 0.018 -> 0.014
    assert v["kp_shape"] == C.HOLDS                 # 1.8 -> 2.1 (+17 %)
    assert v["kp_harmonics"] == C.HOLDS             # 6 % >= 5 %, > 0.1 %
    assert v["pilot_shape"] == C.HOLDS              # 2.0+ Hz vs 1.0 Hz
    assert v["muscles_14_16"] == C.FAILS            # 20 % at kp = 0
    assert v["activation_growth"] == C.HOLDS        # 0.10 -> 0.12 -> 0.20


def test_missing_numbers_are_not_evaluated():
    v = {e["key"]: e["verdict"] for e in C.verdicts("empty", {"settings": {}, "bare": {}})}
    assert set(v.values()) == {C.NOT_EVALUATED}
    nums = _numbers()
    nums["harmonics"] = {}
    v = {e["key"]: e["verdict"] for e in C.verdicts("no sweeps", nums)}
    assert v["kp_harmonics"] == C.NOT_EVALUATED and v["kp_low_gain"] == C.FAILS


def _rederive(rows):
    """Two verdicts from the CSV numbers by the rules as written in docs/claims.md."""
    out = {}
    for r in rows:
        n = json.loads(r["numbers"])
        if r["key"] == "kp_low_gain":
            out[r["key"]] = "holds" if n["gain_0.8hz_kp1.25"] > 1.05 * n["gain_0.8hz_kp0"] else "does not hold"
        if r["key"] == "alpha_resonance":
            up = n["resonance_hz_alpha5"] > 1.05 * n["resonance_hz_alpha1"]
            down = n["peak_alpha5"] < 0.95 * n["peak_alpha1"]
            out[r["key"]] = "holds" if up and down else "does not hold"
    return out


def test_written_csv_rederives_two_verdicts(tmp_path):
    entries = C.verdicts("test", _numbers())
    write_claims(tmp_path, entries, {"test": {"settings": {}}})
    rows = list(csv.DictReader((tmp_path / "claims.csv").open()))
    assert len(rows) == len(C.CLAIMS)
    mine = _rederive(rows)
    theirs = {r["key"]: r["verdict"] for r in rows}
    assert mine == {k: theirs[k] for k in mine} and len(mine) == 2
    table = (tmp_path / "claims.md").read_text()
    assert "| kp raises the gain below 1 Hz | does not hold |" in table


@pytest.mark.slow
def test_default_reading_end_to_end(tmp_path):
    """The default reading run for real: the written verdicts re-derived from claims.csv;
    without the reflex (kp = 0, no muscle on a clip kink) the linearised gain is the
    nonlinear sweep's fundamental at 1 m/s^2 to 1 %; with it, muscles at a0 = 0 are
    activated on lengthening only (a rectifier: its mean shifts the posture), so the two
    differ, but the kp verdict must be the same from either."""
    run_claims(tmp_path, readings=[C.DEFAULT], log=lambda s: None)
    rows = list(csv.DictReader((tmp_path / "claims.csv").open()))
    mine = _rederive(rows)
    assert mine == {r["key"]: r["verdict"] for r in rows if r["key"] in mine}
    check = json.loads((tmp_path / "claims_numbers.json").read_text())["linear_check"]
    assert len(check) == 3 * 3
    assert max(abs(r["relative_difference"]) for r in check if r["setting"].startswith("kp=0,")) < 0.01
    n = json.loads(next(r for r in rows if r["key"] == "kp_low_gain")["numbers"])
    assert (n["ratio"] > 1.05) == (n["sweep_ratio"] > 1.05)


def test_cli_rejects_an_unknown_reading(capsys):
    """One clear line and exit code 2, before any computation."""
    from pilotbdft.cli import main
    assert main(["claims", "--readings", "default;no such reading", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pilotbdft: error: --readings: unknown reading")


def test_report_states_missing_numbers_as_not_evaluated():
    """The reproduce report: NaN metrics and a missing claims study read "not evaluated";
    the J breakdown and the clipped share are reported per setting."""
    import math
    from types import SimpleNamespace
    from pilotbdft.analysis.report import report_text
    opt = SimpleNamespace(a0=[0.0, 0.2, 0.1], breakdown={"J": 2.0, "J_posture": 1.5, "J_work": 0.5,
                                                        "posture_share": 0.75},
                          operating={"share_active": 2 / 3})
    row = {k: math.nan for k in ("peak_hz", "peak_gain", "phase90_hz", "peak_to_plateau",
                                 "low_freq_gain", "lin_mode_hz", "lin_mode_damping",
                                 "lin_low_freq_gain")}
    text = report_text({(0.0, 1.0): opt}, {(0.0, 1.0): row}, ["A", "B", "C"], None)
    assert "| kp=0, alpha=1 | not evaluated |" in text
    assert "| kp=0, alpha=1 | 2 | 1.5 | 0.5 | 75.00 % | 33 % | 2 B 0.200" in text
    assert "every finding is not evaluated" in text
