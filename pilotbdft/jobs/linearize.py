"""Job: the pilot linearised at the operating point of a setting, as a python-control
state-space model, written as `.npz` and MATLAB `.mat` with a JSON summary."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["run_linearize", "pilot_statespace", "linear_check_warned", "LinearCheckWarning"]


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
              model_options=None, check=True):
    """The linear pilot (`control.StateSpace`, named states, inputs and outputs; see
    `analysis.statespace` and `analysis.linear_pilot`). With `out`, writes `pilot.npz`,
    `pilot.mat` and `linearize.json` (setting, a0 and its origin, the operating point and
    the kink rule, reduction and its error, modes, and with `check` the comparison with
    harmonic balance at a small amplitude, warned about when it differs)."""
    from ..analysis.linear import modes
    from ..pilot.assembly import build_pilot_model
    pm = build_pilot_model(params, **(model_options or {}))
    sys, a0v, origin = pilot_statespace(pm, kp, alpha, kv, a0, store_dir or out, reduce_to=reduce_to,
                                        order=order, max_hz=max_hz, inputs=inputs,
                                        outputs=outputs)
    lp = sys.linear_pilot
    sys.check = linear_check_warned(lp) if check else {"verdict": "not evaluated: not asked for"}
    if out is not None:
        from ..io.files import write_json
        from ..vehicle import save_statespace
        out = Path(out)
        meta = {"kp": kp, "alpha": alpha, "kv": kv, "a0_origin": origin,
                "a0": None if a0v is None else dict(zip(pm.muscle_labels, map(float, a0v))),
                "conventions": "airframe axes x forward, y up, z right; stick angle positive "
                               "= grip to the right; grip force = force of the forearm on "
                               "hand + stick at the wrist"}
        for suffix in (".npz", ".mat"):
            save_statespace(sys, out / f"pilot{suffix}", meta)
        f, z = modes(np.asarray(sys.A, float))
        summary = dict(meta, linear_pilot=lp.summary(), check=sys.check, states=sys.nstates,
                       inputs=list(sys.input_labels), outputs=list(sys.output_labels),
                       units=dict(getattr(sys, "units", {}), a0="1", kp="1", kv="1", alpha="1"),
                       modes=[{"frequency_hz": float(a), "damping_ratio": float(b)}
                              for a, b in zip(f, z)],
                       reduction=sys.reduction.to_dict() if getattr(sys, "reduction", None) else None)
        write_json(out / "linearize.json", summary)
    return sys


def linear_check_warned(lp) -> dict:
    """`analysis.linear_pilot.linear_check` of `lp`, with a warning when it does not agree.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot.

    Returns
    -------
    dict
        The check record.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.linear_pilot import linear_pilot
    >>> pm = build_pilot_model(with_pilot=False)
    >>> linear_check_warned(linear_pilot(pm, pm.equations().param_vector()))["verdict"]
    'agrees'
    """
    import warnings
    from ..analysis.linear_pilot import check_message, linear_check
    record = linear_check(lp)
    message = check_message(record)
    if message:
        warnings.warn(message, LinearCheckWarning, stacklevel=2)
    return record


class LinearCheckWarning(UserWarning):
    """The linear pilot differs from the nonlinear one at a small amplitude."""
