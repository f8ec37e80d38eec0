"""Overrides of pilot input data: plain SI numbers merged by key path into the data file's
structure before the reader validates it. Muscles and heads (TOML arrays of tables) are
addressed by number, label or MoBL name."""
from __future__ import annotations

import copy
from typing import Any, Mapping

import numpy as np

from pilotbdft.pilot.schema import PilotDataError, _plain
from pilotbdft.pilot.units import KIND, si_unit

__all__ = ["apply_overrides", "deep_merge"]


def deep_merge(dst: dict, src: Mapping) -> None:
    """Merge nested mapping src into dst in place (copies of src's leaves).

    Parameters
    ----------
    dst : dict
        Changed in place.
    src : Mapping
        Its tables merge into those of `dst`; its other values replace them.

    Returns
    -------
    None

    Examples
    --------
    >>> d = {"stick": {"length": 0.5, "mass": 1.0}}
    >>> deep_merge(d, {"stick": {"length": 0.6}})
    >>> d
    {'stick': {'length': 0.6, 'mass': 1.0}}
    """
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            deep_merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def _matches(item: Any, key: Any) -> bool:
    """An element of a TOML array of tables addressed by number, label or mobl_name."""
    return isinstance(item, dict) and str(key) in {
        str(item.get(f)) for f in ("number", "label", "mobl_name") if f in item}


def _override_value(old: Any, key: str, value: Any) -> Any:
    """An override leaf: plain SI numbers become {value, unit=SI, source='override'}."""
    if isinstance(value, Mapping) and "value" in value:
        new = dict(value)
        if key in KIND:
            new.setdefault("unit", si_unit(key))
        new.setdefault("source", "override")
        return new
    is_number = isinstance(value, (int, float, list, tuple, np.ndarray)) and not isinstance(value, bool)
    if is_number and (isinstance(old, dict) or key in KIND):
        new = {"value": _plain(value), "unit": si_unit(key), "source": "override"}
        if isinstance(old, dict) and "frame" in old:
            new["frame"] = old["frame"]
        return new
    return copy.deepcopy(value)


def _apply(node: dict, overrides: Mapping, path: str) -> None:
    for key, value in overrides.items():
        kp = f"{path}.{key}" if path else str(key)
        old = node.get(key)
        if isinstance(old, list) and isinstance(value, Mapping):
            _override_items(old, value, kp)
        elif isinstance(value, Mapping) and "value" not in value:
            if old is None:
                node[key] = old = {}
            if not isinstance(old, dict) or "value" in old:
                raise PilotDataError(kp, "override is a table but the data file has a value here")
            _apply(old, value, kp)
        else:
            node[key] = _override_value(old, key, value)


def _override_items(items: list, overrides: Mapping, path: str) -> None:
    for ident, value in overrides.items():
        hit = [it for it in items if _matches(it, ident)]
        if len(hit) != 1 or not isinstance(value, Mapping):
            raise PilotDataError(f"{path}[{ident}]", "override must address exactly one entry "
                                                     "(by number, label or mobl_name) with a table")
        _apply(hit[0], value, f"{path}[{ident}]")


def apply_overrides(raw: dict, overrides: Mapping) -> None:
    """Merge SI overrides into input data in place (as ``load_pilot`` does).

    Parameters
    ----------
    raw : dict
        Input data in the data file's structure; changed in place.
    overrides : Mapping
        Nested overrides; a plain number becomes ``{value, unit: SI, source: "override"}``.

    Returns
    -------
    None

    Examples
    --------
    >>> raw = {"stick": {"length": {"value": 50, "unit": "cm", "source": "S1"}}}
    >>> apply_overrides(raw, {"stick": {"length": 0.6}})
    >>> raw["stick"]["length"]
    {'value': 0.6, 'unit': 'm', 'source': 'override'}
    """
    _apply(raw, overrides, "")
