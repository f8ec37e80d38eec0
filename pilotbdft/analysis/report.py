"""`pilotbdft reproduce`: the chapter's figure analogs, trend metrics per setting, the cost
breakdown and operating point per setting, and the claims study's verdicts.

Nothing in the report is written by hand: every verdict comes from the claims study's
stated rules (analysis.claims), every number from the runs of this folder; missing numbers
read "not evaluated".
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pilotbdft.analysis.metrics import LOW_FREQ_HZ, trend_metrics
from pilotbdft.analysis.activations.optimize import optimize_activations
from pilotbdft.analysis.steady.sweep import Setting, SweepIO, SweepRunner

__all__ = ["GRID_KP", "GRID_ALPHA", "BDFT_SETTINGS", "ReportHooks", "reproduce", "report_text"]

GRID_KP = (0.0, 0.5, 1.25)
GRID_ALPHA = (1.0, 3.0, 5.0)
BDFT_SETTINGS = ((0.0, 1.0), (0.5, 1.0), (1.25, 1.0), (0.5, 5.0), (1.25, 5.0))


@dataclass(frozen=True)
class ReportHooks:
    """How `reproduce` gets its numbers and draws: each None computes afresh or skips.

    Parameters
    ----------
    log : callable
        Called with a line of progress text.
    progress_factory : callable, optional
        ``progress_factory(total, desc)`` -> a bar with update() and close(), per sweep.
    activations : callable, optional
        ``activations(kp, alpha)`` -> OptimResult (default: optimised afresh).
    sweep : callable, optional
        ``sweep(runner, setting, a0, bar)`` -> Dataset (default: swept afresh); the
        reproduce job passes versions backed by the result store.
    figures : module, optional
        The figure functions (``pilotbdft.plotting``, passed by the job: analysis does not
        draw); None writes the report without figures.
    claims : callable, optional
        ``claims()`` -> the claims study's Markdown (jobs.claims); without it every
        finding reads "not evaluated".

    Examples
    --------
    >>> ReportHooks(log=lambda line: None).figures is None
    True
    """
    log: Callable = print
    progress_factory: Callable | None = None
    activations: Callable | None = None
    sweep: Callable | None = None
    figures: object = None
    claims: Callable | None = None


def reproduce(pm, bare_pm, out, freqs, hooks=None):
    """Figures, trend metrics and report.md in `out` for model `pm` (and the bare stick
    `bare_pm`) over `freqs` (Hz); `hooks` (`ReportHooks`) supply the numbers and the
    figures. Returns the report's path."""
    h = hooks or ReportHooks()
    log, progress_factory, figures, claims = h.log, h.progress_factory, h.figures, h.claims
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    activations = h.activations or (lambda kp, alpha: optimize_activations(
        pm, "gradient", kp=kp, kv=0.0, alpha=alpha))
    sweep = h.sweep or (lambda runner, s, a0, bar: runner.run(s, freqs, a0, SweepIO(progress=bar)))
    if figures:
        figures.muscle_curves(out / "fig3-10_muscle_curves.png")
    opts = {}
    for kp in GRID_KP:
        for alpha in GRID_ALPHA:
            log(f"activations for kp={kp:g}, alpha={alpha:g} ...")
            opts[(kp, alpha)] = activations(kp, alpha)
    if figures:
        figures.activation_bars([opts[k] for k in sorted(opts)], out / "fig3-16_activations.png")
    runner, res = SweepRunner(pm), {}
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
        figures.bode(list(res.values()) + [bare], out / "study_bode.png",
                     title="BDFT over (kp, alpha)")
        figures.spectrogram([a, b], out / "fig3-20_spectrogram.png")
    rows = {k: {**trend_metrics(v), **_linear(pm, opts[k], *k)} for k, v in res.items()}
    rows["bare"] = {**trend_metrics(bare), **_linear(bare_pm, None, 0.0, 1.0)}
    table = None
    if claims is not None:
        log("claims study ...")
        table = claims()
    text = report_text(opts, rows, pm.muscle_labels, table)
    (out / "report.md").write_text(text)
    (out / "trends.json").write_text(json.dumps({str(k): v for k, v in rows.items()}, indent=2))
    return out / "report.md"


def _linear(pm, opt, kp, alpha):
    """Linear-pilot metrics at the setting's operating point (prefixed lin_)."""
    from pilotbdft.analysis.claims import linear_numbers
    values = {"alpha": alpha}
    if pm.muscles:
        values.update(a0=np.asarray(opt.a0, float), kp=kp)
    return linear_numbers(pm, pm.equations().param_vector(values))


def _f(v, fmt):
    return "not evaluated" if v is None or not np.isfinite(v) else format(v, fmt)


def _pct(share):
    return "not evaluated" if share is None or not np.isfinite(share) else f"{100 * share:.2f} %"


def report_text(opts, rows, labels, claims_md=None) -> str:
    """The report's Markdown from the optimiser results, trend rows and claims table."""
    L = ["# Reproduction of the chapter's section 3.7", "",
         "Default model reading (reflex about the operating point; see docs/claims.md), "
         "lateral excitation 1 m/s^2, activations optimised per setting (gradient method). "
         "Figures: `fig3-10_muscle_curves.png`, `fig3-16_activations.png`, `fig3-17_bdft.png`, "
         "`fig3-18_with_without_pilot.png`, `fig3-20_spectrogram.png`, `study_bode.png`.", "",
         "## Trend metrics", "",
         "Swept: peak by a parabola in (log f, log gain) around the largest sample, the 90 deg "
         "phase crossing, peak over the lowest-frequency gain, the gain at "
         f"{LOW_FREQ_HZ:g} Hz, and the largest harmonic (orders 2, 3) below 1 Hz in % of the "
         "fundamental. Linearised at the operating point (exact for small amplitudes): the "
         "dominant mode and the gain at the same frequency.", "",
         "| setting | peak [Hz] | peak gain | 90 deg [Hz] | peak/plateau | gain 0.8 Hz | "
         "HD2 / HD3 < 1 Hz [%] | mode [Hz] (zeta) | linear gain 0.8 Hz |",
         "|---|---|---|---|---|---|---|---|---|"]
    for k, t in rows.items():
        name = "bare stick" if k == "bare" else f"kp={k[0]:g}, alpha={k[1]:g}"
        hd = f"{_f(t.get('hd2_pct_below_1hz'), '.2f')} / {_f(t.get('hd3_pct_below_1hz'), '.2f')}"
        L.append(f"| {name} | {_f(t['peak_hz'], '.2f')} | {_f(t['peak_gain'], '.4f')} | "
                 f"{_f(t['phase90_hz'], '.2f')} | {_f(t['peak_to_plateau'], '.2f')} | "
                 f"{_f(t['low_freq_gain'], '.4f')} | {hd} | {_f(t['lin_mode_hz'], '.2f')} "
                 f"({_f(t['lin_mode_damping'], '.2f')}) | {_f(t['lin_low_freq_gain'], '.4f')} |")
    L += ["", "## Cost breakdown and operating point per setting", "",
          "J = posture term + work term (eq. 59, SI weights 1). Clipped: muscles with a = 0 or "
          "a = 1 at the operating point (the reflex then acts one-sided or not at all).", "",
          "| setting | J | posture term | work term | posture share | muscles clipped | "
          "largest a0 |", "|---|---|---|---|---|---|---|"]
    for (kp, alpha), r in sorted(opts.items()):
        bd, op = r.breakdown or {}, r.operating or {}
        a0 = np.asarray(r.a0)
        tops = ", ".join(f"{i + 1} {labels[i]} {a0[i]:.3f}" for i in np.argsort(a0)[::-1][:3])
        share = op.get("share_active")
        clipped = "not evaluated" if share is None else f"{100 * (1 - share):.0f} %"
        L.append(f"| kp={kp:g}, alpha={alpha:g} | {_f(bd.get('J'), '.4g')} | "
                 f"{_f(bd.get('J_posture'), '.4g')} | {_f(bd.get('J_work'), '.3g')} | "
                 f"{_pct(bd.get('posture_share'))} | "
                 f"{clipped} | {tops} |")
    L += ["", "## The chapter's findings", ""]
    L += [claims_md.split("\n", 2)[2] if claims_md else
          "Claims study not run: every finding is not evaluated."]
    return "\n".join(L) + "\n"
