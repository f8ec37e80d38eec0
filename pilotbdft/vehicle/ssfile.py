"""State-space models in files: `.npz` or MATLAB `.mat` holding A, B, C, D and the state,
input and output names (plus units and a JSON metadata string). Used for the linearised
pilot (written) and for vehicle models (read)."""
from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import scipy.io

__all__ = ["save_statespace", "load_statespace"]


def save_statespace(sys, path, meta=None) -> Path:
    """Write A, B, C, D with state/input/output names (and units, reduction, `meta` as
    attributes) to `.npz` or MATLAB `.mat` (scipy.io.savemat), chosen by the suffix."""
    path = Path(path)
    if path.suffix not in (".npz", ".mat"):
        raise ValueError(f"state-space file must end in .npz or .mat, got {path.name}")
    units = getattr(sys, "units", {}) or {}
    # MATLAB wants cell arrays of strings (object arrays); numpy wants plain str arrays
    text = (lambda v: np.array(v, dtype=object)) if path.suffix == ".mat" else \
        (lambda v: np.array(v, dtype=str))
    extra = dict(meta or {})
    if getattr(sys, "reduction", None) is not None:
        extra["reduction"] = sys.reduction.to_dict()
    data = {k: np.asarray(getattr(sys, k), float) for k in "ABCD"}
    data.update(states=text(sys.state_labels), inputs=text(sys.input_labels),
                outputs=text(sys.output_labels),
                input_units=text([units.get(n, "") for n in sys.input_labels]),
                output_units=text([units.get(n, "") for n in sys.output_labels]),
                meta_json=json.dumps(extra, default=float))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    if path.suffix == ".npz":
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
    else:
        scipy.io.savemat(tmp, data)
    tmp.replace(path)
    return path


def _names(v):
    arr = np.atleast_1d(np.squeeze(np.asarray(v, dtype=object)))
    return [str(np.squeeze(s)).strip() for s in arr] if arr.size else []


def load_statespace(path) -> control.StateSpace:
    """Read a `.npz` or `.mat` written by `save_statespace` (or any file holding A, B, C, D
    and optionally `states`, `inputs`, `outputs` name lists)."""
    path = Path(path)
    if path.suffix == ".npz":
        raw = dict(np.load(path, allow_pickle=False))
    elif path.suffix == ".mat":
        raw = scipy.io.loadmat(path)
    else:
        raise ValueError(f"state-space file must end in .npz or .mat, got {path.name}")
    missing = [k for k in "ABCD" if k not in raw]
    if missing:
        raise ValueError(f"{path.name}: missing matrices {missing}")
    A, B, C, D = (np.atleast_2d(np.asarray(raw[k], float)) for k in "ABCD")
    kw = {k: _names(raw[k]) for k in ("states", "inputs", "outputs") if k in raw and np.size(raw[k])}
    sys = control.ss(A, B, C, D, **kw)
    units = {}
    for names, key in (("inputs", "input_units"), ("outputs", "output_units")):
        if key in raw and names in kw:
            units.update(zip(kw[names], _names(raw[key])))
    sys.units = units
    sys.meta = json.loads(str(np.squeeze(raw["meta_json"]))) if "meta_json" in raw else {}
    return sys
