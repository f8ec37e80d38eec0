"""Job: the pilot linearised at the operating point of a setting, as a python-control
state-space model, written as `.npz` and MATLAB `.mat` with a JSON summary."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["run_linearize", "pilot_statespace"]


def pilot_statespace(pm, kp=0.5, alpha=1.0, kv=0.0, a0=None, store_dir=None, **kw):
    """(StateSpace, a0, a0 origin) of the pilot at the equilibrium of a setting. `a0`: a
    value, a list, a comma list or a file (see `jobs.activations`), or None to optimise
    (committed to the result store in `store_dir`). Keywords go to
    `analysis.statespace.linearize_pilot`."""
    from ..analysis.statespace import linearize_pilot
    from ._base import open_store
    from .activations import activations
    eq = pm.equations()
    values = {"alpha": alpha}
    a0v, origin = None, "none (no muscles)"
    if pm.muscles:
        store = open_store(store_dir or Path(tempfile.gettempdir()) / "pilotbdft-a0")
        a0v, res = activations(pm, a0, store, kp, kv, alpha)
        origin = "given" if res is None else f"optimised (eq. 59, J = {res.J:.4g})"
        values.update(kp=kp, kv=kv, a0=a0v)
    return linearize_pilot(pm, eq.param_vector(values), **kw), a0v, origin


def run_linearize(params=None, *, kp=0.5, alpha=1.0, kv=0.0, a0=None, reduce_to=None, order=None,
              max_hz=None, inputs=None, outputs=None, out=None, store_dir=None,
              model_options=None):
    """The linearised pilot (`control.StateSpace`, named states, inputs and outputs; see
    `analysis.statespace`). With `out`, writes `pilot.npz`, `pilot.mat` and
    `linearize.json` (setting, a0 and its origin, reduction and its error, modes)."""
    from ..analysis.linear import modes
    from ..analysis.statespace import reflex_kinks
    from ..pilot.assembly import build_pilot_model
    pm = build_pilot_model(params, **(model_options or {}))
    sys, a0v, origin = pilot_statespace(pm, kp, alpha, kv, a0, store_dir or out, reduce_to=reduce_to,
                                        order=order, max_hz=max_hz, inputs=inputs,
                                        outputs=outputs)
    if out is not None:
        from ..vehicle import save_statespace
        out = Path(out)
        meta = {"kp": kp, "alpha": alpha, "kv": kv, "a0_origin": origin,
                "a0": None if a0v is None else [float(v) for v in a0v],
                "reflex_on_clip": reflex_kinks(pm, a0v, kp, kv),
                "conventions": "airframe axes x forward, y up, z right; stick angle positive "
                               "= grip to the right; grip force = force of the forearm on "
                               "hand + stick at the wrist"}
        for suffix in (".npz", ".mat"):
            save_statespace(sys, out / f"pilot{suffix}", meta)
        f, z = modes(np.asarray(sys.A, float))
        summary = dict(meta, states=sys.nstates, inputs=list(sys.input_labels),
                       outputs=list(sys.output_labels), units=getattr(sys, "units", {}),
                       modes=[{"frequency_hz": float(a), "damping_ratio": float(b)}
                              for a, b in zip(f, z)],
                       reduction=sys.reduction.to_dict() if getattr(sys, "reduction", None) else None)
        (out / "linearize.json").write_text(json.dumps(summary, indent=2, default=float))
    return sys
