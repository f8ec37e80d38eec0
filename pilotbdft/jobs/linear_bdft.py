"""Linear BDFT preview: the linear pilot of each setting (and the bare stick), from the modal
split (`analysis.linear.pilot`): any number of frequencies in milliseconds once a0 and the
equilibrium are known, and each checked against harmonic balance at a small amplitude.
Activations come by the same policy as the main job (given, or optimised and cached in the
result store)."""
from __future__ import annotations

import csv
import io

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.io.files import atomic_text
from pilotbdft.jobs._base import Outputs, no_progress, open_store
from pilotbdft.jobs.activations import Activations
from pilotbdft.jobs.activations import prefetch
from pilotbdft.jobs.bdft import DEFAULT_SETTINGS

__all__ = ["run_linear_bdft"]


def _case(pm, act, a0_store, setting, progress):
    """(label, model, parameter values) of a pilot setting."""
    s = setting
    a = act.resolve(pm, a0_store, s, progress)[0] if pm.muscles else None
    values = {"alpha": s.alpha, **({"kp": s.kp, "kv": s.kv, "a0": a} if pm.muscles else {})}
    return s.label, pm, values


@recorded("run_linear_bdft")
def run_linear_bdft(out, freqs, settings=DEFAULT_SETTINGS, *, params=None, model=None,
                    activations=None, progress=no_progress, check=True) -> xr.Dataset:
    """Gain and phase of the linear pilot of every setting (and the bare stick).

    Writes `linear_bdft.csv` and `summary.json` (per setting: the operating point, the kink
    rule and, with `check`, the comparison with harmonic balance at a small amplitude) in
    the output folder.

    Parameters
    ----------
    out : str, Path or Outputs
        The output folder (its result store keeps optimised a0).
    freqs : array_like
        Frequencies, Hz.
    settings : sequence of Setting
        The settings (their amplitude is not used); ``pilot=False``: the bare stick.
        Default: the chapter's two settings and the bare stick.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    model : ModelOptions, optional
        How the pilot is built (default `ModelOptions()`); the bare stick is built with
        the default options.
    activations : Activations, optional
        a0 of each setting (default: optimised by eq. 59, kept in the result store).
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).
    check : bool
        Compare each linear pilot with harmonic balance at a small amplitude (warned about
        when it differs).

    Returns
    -------
    xarray.Dataset
        gain (rad/(m/s^2)) and phase (deg) over (setting, frequency).

    Examples
    --------
    >>> import tempfile
    >>> from pilotbdft.jobs._base import PILOT_SETTINGS
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = run_linear_bdft(tempfile.mkdtemp(), [1.0, 2.0], PILOT_SETTINGS[:1],
    ...                      activations=Activations(a0=0.05), check=False)
    >>> ds["gain"].dims
    ('setting', 'frequency')
    """
    from pilotbdft.analysis.linear.pilot import linear_pilot
    from pilotbdft.io.files import write_json
    from pilotbdft.jobs.linearize import linear_check_warned
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    freqs = np.asarray(freqs, float)
    pm = build_pilot_model(params, model)
    act = activations or Activations()
    store = open_store(Outputs.of(out).folder)
    a0_store = act.store(store)
    prefetch(pm, a0_store, act.a0, [(s.kp, s.kv, s.alpha) for s in settings if s.pilot],
             act.method, progress)
    cases = [_case(pm, act, a0_store, s, progress) if s.pilot else
             ("bare stick", build_pilot_model(params, with_pilot=False), {}) for s in settings]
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
                                     "(analysis.linear.pilot)"})
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["setting", "frequency_hz", "gain_rad_per_mps2", "phase_deg"])
    w.writerows([s, f"{f:.9g}", f"{g:.9g}", f"{p:.9g}"] for s, gs, ps in zip(labels, gains, phases)
                for f, g, p in zip(freqs, gs, ps))
    atomic_text(store.path.parent / "linear_bdft.csv", buf.getvalue())
    from pilotbdft.io.units import LINEAR_PILOT_UNITS
    write_json(store.path.parent / "summary.json", {"settings": summary,
                                                    "units": LINEAR_PILOT_UNITS})
    return ds
