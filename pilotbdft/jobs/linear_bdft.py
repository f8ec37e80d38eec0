"""Linear BDFT preview: the linearised response of each setting (and the bare stick) at its
static equilibrium, from the modal split (analysis.linear.linear_bdft): any number of
frequencies in milliseconds once a0 and the equilibrium are known. Activations come by the
same policy as the main job (given, or optimised and cached in the result store)."""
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
                    progress=no_progress) -> xr.Dataset:
    """Gain (rad/(m/s^2)) and phase (deg) of the linearised model for every (kp, alpha) in
    `settings` (and the bare stick) over `freqs` (Hz); writes `linear_bdft.csv` in `out`.
    Returns a Dataset over (setting, frequency)."""
    from ..analysis.bdft import equilibrium
    from ..analysis.linear import linear_bdft
    from ..analysis.operating import reflex_params
    from ..analysis.sweep import Setting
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
    gains, phases = [], []
    for _, model, values in cases:
        eq = model.equations()
        pv = reflex_params(model, eq.param_vector(values))   # l_op as the reading requires
        x_eq, _ = equilibrium(eq, pv, eq.state_vector(model.initial_state(0.0)))
        g, p = linear_bdft(eq, x_eq, pv, freqs)
        gains.append(g)
        phases.append(p)
    labels = [c[0] for c in cases]
    ds = xr.Dataset({"gain": (("setting", "frequency"), np.array(gains), {"units": "rad/(m/s^2)"}),
                     "phase": (("setting", "frequency"), np.array(phases), {"units": "deg"})},
                    coords={"setting": labels, "frequency": ("frequency", freqs, {"units": "Hz"})},
                    attrs={"method": "linearised at the static equilibrium (modal split)"})
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["setting", "frequency_hz", "gain_rad_per_mps2", "phase_deg"])
    w.writerows([s, f"{f:.9g}", f"{g:.9g}", f"{p:.9g}"] for s, gs, ps in zip(labels, gains, phases)
                for f, g, p in zip(freqs, gs, ps))
    atomic_text(store.path.parent / "linear_bdft.csv", buf.getvalue())
    return ds
