"""`pilotbdft reproduce`: the chapter's figure analogs and a report that checks each claim
of section 3.7 against our numbers, honestly either way."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .optimize import optimize_activations
from .sweep import Setting, SweepRunner, trend_numbers

GRID_KP = (0.0, 0.5, 1.25)
GRID_ALPHA = (1.0, 3.0, 5.0)
BDFT_SETTINGS = ((0.0, 1.0), (0.5, 1.0), (1.25, 1.0), (0.5, 5.0), (1.25, 5.0))
CHAPTER_TOP = {"BRA": 0.30, "BRD": 0.20, "PT": 0.10}   # section 3.7, muscles 14, 15, 16


def _low_harmonics(ds, fmax=1.0):
    """Mean share of response power outside the excitation frequency below fmax."""
    f = ds["frequency"].values
    share = ds["outside_power_share"].values
    low = share[f < fmax]
    return float(np.mean(low)) if low.size else float("nan")


def reproduce(pm, bare_pm, out, freqs, log=print, progress_factory=None, activations=None,
              sweep=None, figures=None):
    """Figures and report.md for the chapter's claims. `activations(kp, alpha)` (an
    OptimResult) and `sweep(runner, setting, a0, bar)` (a Dataset) default to computing
    afresh; the reproduce job passes versions backed by the result store. `figures`: the
    figure functions (``pilotbdft.plotting``, passed by the job: analysis does not draw);
    None writes the report without figures."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    activations = activations or (lambda kp, alpha: optimize_activations(
        pm, "gradient", kp=kp, kv=0.0, alpha=alpha))
    sweep = sweep or (lambda runner, s, a0, bar: runner.run(s, freqs, a0, bar))
    if figures:
        figures.muscle_curves(out / "fig3-10_muscle_curves.png")
    opts = {}
    for kp in GRID_KP:
        for alpha in GRID_ALPHA:
            log(f"activations for kp={kp:g}, alpha={alpha:g} ...")
            opts[(kp, alpha)] = activations(kp, alpha)
    if figures:
        figures.activation_bars([opts[k] for k in sorted(opts)], out / "fig3-16_activations.png")
    runner = SweepRunner(pm)
    res = {}
    for kp, alpha in BDFT_SETTINGS:
        log(f"BDFT for kp={kp:g}, alpha={alpha:g} ...")
        bar = progress_factory(len(freqs), f"kp={kp:g} alpha={alpha:g}") if progress_factory else None
        res[(kp, alpha)] = sweep(runner, Setting(kp, 0.0, alpha), opts[(kp, alpha)].a0, bar)
        if bar:
            bar.close()
    bare = sweep(SweepRunner(bare_pm), Setting(0, 0, 1, 1.0, False), None, None)
    a, b = res[(0.5, 1.0)], res[(1.25, 5.0)]
    if figures:
        figures.bode([a, b], out / "fig3-17_bdft.png")
        figures.bode([a, b, bare], out / "fig3-18_with_without_pilot.png",
                     title="BDFT with and without the pilot")
        figures.bode(list(res.values()) + [bare], out / "study_bode.png", title="BDFT over (kp, alpha)")
        figures.spectrogram([a, b], out / "fig3-20_spectrogram.png")
    trends = {k: trend_numbers(v) for k, v in res.items()}
    trends["bare"] = trend_numbers(bare)
    text = _report(opts, res, bare, trends, pm.muscle_labels)
    (out / "report.md").write_text(text)
    (out / "trends.json").write_text(json.dumps({str(k): v for k, v in trends.items()}, indent=2))
    return out / "report.md"


def _verdict(ok):
    return "**shown by our model**" if ok else "**not shown by our model**"


def _report(opts, res, bare, tr, labels):
    L = ["# Reproduction of the chapter's section 3.7 claims", "",
         "Numbers from `pilotbdft reproduce` (default pilot data, lateral excitation 1 m/s^2, "
         "activations optimised per setting with the gradient method). Figures in this folder: "
         "`fig3-10_muscle_curves.png`, `fig3-16_activations.png`, `fig3-17_bdft.png`, "
         "`fig3-18_with_without_pilot.png`, `fig3-20_spectrogram.png`, `study_bode.png`.", ""]
    L += ["## Trend numbers", "", "| setting | resonance [Hz] | peak gain [rad/(m/s^2)] | mean gain < 1 Hz |",
          "|---|---|---|---|"]
    for k, t in tr.items():
        name = "bare stick" if k == "bare" else f"kp={k[0]:g}, alpha={k[1]:g}"
        L.append(f"| {name} | {t['resonance_hz']:.2f} | {t['peak_gain']:.4f} | {t['low_freq_gain']:.4f} |")
    L.append("")
    # claim 1: alpha 1 -> 5 raises the resonance and lowers the peak
    L += ["## Claims", ""]
    detail = []
    for kp in (0.5, 1.25):
        t1, t5 = tr[(kp, 1.0)], tr[(kp, 5.0)]
        detail.append((t5["resonance_hz"] > t1["resonance_hz"] and t5["peak_gain"] < t1["peak_gain"],
                       f"   - kp={kp:g}: resonance {t1['resonance_hz']:.2f} -> {t5['resonance_hz']:.2f} Hz, "
                       f"peak {t1['peak_gain']:.4f} -> {t5['peak_gain']:.4f}"))
    L.append("1. *Alpha 1 to 5 raises the resonant frequency and lowers the peak*: "
             f"{_verdict(all(ok for ok, _ in detail))}.")
    L += [line for _, line in detail]
    # claim 2: larger kp raises gain below 1 Hz and changes the shape near resonance
    kps = (0.0, 0.5, 1.25)
    g = [tr[(kp, 1.0)]["low_freq_gain"] for kp in kps]
    res_hz = ", ".join(f"{tr[(kp, 1.0)]['resonance_hz']:.2f}" for kp in kps)
    peaks = ", ".join(f"{tr[(kp, 1.0)]['peak_gain']:.4f}" for kp in kps)
    ok2 = g[2] > g[0]
    L.append(f"2. *Larger kp raises the gain below 1 Hz*: {_verdict(ok2)}. Mean gain below 1 Hz at "
             f"alpha=1 for kp = 0, 0.5, 1.25: {g[0]:.4f}, {g[1]:.4f}, {g[2]:.4f}. Near resonance "
             f"(shape): resonance {res_hz} Hz, peak {peaks}.")
    # claim 3: strong harmonics at low frequency for kp = 1.25
    h = {k: _low_harmonics(v) for k, v in res.items()}
    ok3 = h[(1.25, 5.0)] > h[(0.5, 1.0)] and h[(1.25, 5.0)] > 0.01
    L.append(f"3. *Strong harmonics at low frequency for kp = 1.25*: {_verdict(ok3)}. Share of the "
             f"stick-angle power outside the excitation frequency below 1 Hz: kp=1.25/alpha=5 "
             f"{100 * h[(1.25, 5.0)]:.2f} %, kp=1.25/alpha=1 {100 * h[(1.25, 1.0)]:.2f} %, kp=0.5/alpha=1 "
             f"{100 * h[(0.5, 1.0)]:.2f} % (the spectrogram shows the harmonics).")
    tb, tp = tr["bare"], tr[(0.5, 1.0)]
    ok4 = abs(tp["resonance_hz"] / tb["resonance_hz"] - 1) > 0.05 or abs(tp["peak_gain"] / tb["peak_gain"] - 1) > 0.1
    L.append(f"4. *The pilot changes the bare stick's second-order shape*: {_verdict(ok4)}. Bare stick: "
             f"resonance {tb['resonance_hz']:.2f} Hz, peak {tb['peak_gain']:.4f}; with the pilot "
             f"(kp=0.5, alpha=1): {tp['resonance_hz']:.2f} Hz, {tp['peak_gain']:.4f}.")
    L += ["", "## Activations (Figure 3-16 analog) against the chapter", "",
          "The chapter finds brachialis (14) ~30 %, brachioradialis (15) ~20 % and pronator teres "
          "(16) ~10 % dominating as kp and alpha grow. Ours:", "",
          "| setting | largest a0 (muscle: value) | a0 of BRA / BRD / PT |", "|---|---|---|"]
    for (kp, alpha), r in sorted(opts.items()):
        a0 = np.asarray(r.a0)
        top = np.argsort(a0)[::-1][:3]
        tops = ", ".join(f"{i + 1} {labels[i]}: {a0[i]:.3f}" for i in top)
        sel = [labels.index(n) for n in ("BRA", "BRD", "PT") if n in labels]
        L.append(f"| kp={kp:g}, alpha={alpha:g} | {tops} | {' / '.join(f'{a0[i]:.3f}' for i in sel)} |")
    L += ["", "Differences are expected and not tuned away: our joint stiffness and damping are "
          "stated assumptions (the chapter's Mattaboni 2009 values are not public), our reference "
          "posture and cockpit geometry are assumptions, the muscle lines are straight MoBL-ARMS "
          "origin-insertion lines (wrapping ignored), and the normalising length makes x = 1 at "
          "the reference posture. The cost rewards holding the posture against gravity with the "
          "least squared total work, so the optimum favours muscles whose lines hold the gravity "
          "sag of our posture; with a different posture or joint stiffness the ranking changes."]
    return "\n".join(L) + "\n"
