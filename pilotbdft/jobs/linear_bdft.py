"""Linear BDFT preview: the linear pilot of each setting (and the bare stick), from the modal
split (`analysis.linear_pilot`): any number of frequencies in milliseconds once a0 and the
equilibrium are known, and each checked against harmonic balance at a small amplitude.
Activations come by the same policy as the main job (given, or optimised and cached in the
result store)."""
from __future__ import annotations

import csv
import io

import numpy as np
import xarray as xr

from ..io.files import atomic_text
from ._base import no_progress, open_store
from .activations import activations, prefetch

__all__ = ["run_linear_bdft"]


def run_linear_bdft(out, freqs, settings, kv=0.0, a0=None, params=None, reflex_input="stretch",
                    method="gradient", bare=True, cache=None, muscles=True,
                    progress=no_progress, check=True) -> xr.Dataset:
    """Gain (rad/(m/s^2)) and phase (deg) of the linear pilot for every (kp, alpha) in
    `settings` (and the bare stick) over `freqs` (Hz); writes `linear_bdft.csv` and
    `summary.json` (per setting: the operating point, the kink rule and, with `check`, the
    comparison with harmonic balance at a small amplitude) in `out`. Returns a Dataset over
    (setting, frequency)."""
    from ..analysis.linear_pilot import linear_pilot
    from ..analysis.sweep import Setting
    from ..io.files import write_json
    from .linearize import linear_check_warned
    from ..pilot.assembly import build_pilot_model
    from ..pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    freqs = np.asarray(freqs, float)
    pm = build_pilot_model(params, reflex_input=reflex_input, muscles=muscles)
    store = open_store(out)
    a0_store = open_store(cache, "--cache") if cache else store
    cases = []
    prefetch(pm, a0_store, a0, [(kp, kv, alpha) for kp, alpha in settings], method, progress)
    for kp, alpha in settings:
        a = activations(pm, a0, a0_store, kp, kv, alpha, method, progress)[0] if pm.muscles else None
        values = {"alpha": alpha, **({"kp": kp, "kv": kv, "a0": a} if pm.muscles else {})}
        cases.append((Setting(kp, kv, alpha).label, pm, values))
    if bare:
        cases.append(("bare stick", build_pilot_model(params, with_pilot=False), {}))
    gains, phases, summary = [], [], {}
    for label, model, values in cases:
        lp = linear_pilot(model, model.equations().param_vector(values))
        g, p = lp.bdft(freqs)
        gains.append(g)
        phases.append(p)
        summary[label] = {"linear_pilot": lp.summary(), "check": linear_check_warned(lp) if check
                          else {"verdict": "not evaluated: not asked for"}}
    labels = [c[0] for c in cases]
    ds = xr.Dataset({"gain": (("setting", "frequency"), np.array(gains), {"units": "rad/(m/s^2)"}),
                     "phase": (("setting", "frequency"), np.array(phases), {"units": "deg"})},
                    coords={"setting": labels, "frequency": ("frequency", freqs, {"units": "Hz"})},
                    attrs={"method": "linear pilot at the static equilibrium, kink rule "
                                     "(analysis.linear_pilot)"})
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["setting", "frequency_hz", "gain_rad_per_mps2", "phase_deg"])
    w.writerows([s, f"{f:.9g}", f"{g:.9g}", f"{p:.9g}"] for s, gs, ps in zip(labels, gains, phases)
                for f, g, p in zip(freqs, gs, ps))
    atomic_text(store.path.parent / "linear_bdft.csv", buf.getvalue())
    write_json(store.path.parent / "summary.json", {"settings": summary})
    return ds
