"""A vehicle for pilot-vehicle coupling: the linear map from the stick angle (rad, positive =
grip to the right) to the specific force at the pilot (m/s^2, the pilot model's airframe
axes: `specific_force_lateral` +right, optionally `specific_force_vertical` +up), at the
nominal control gearing. Read from data:

* a state-space file (`.npz` / `.mat`: A, B, C, D, named inputs/outputs; the input named
  `stick_angle` or the only one; outputs named as above, or the first taken as lateral);
* a TOML file with `kind = "transfer_function"` (`num`/`den`, or `zeros`/`poles`/`gain`,
  in s, SI units; roots as reals or [re, im] pairs) or `kind = "rotorcraft_roll"` (the parametric model of
  `vehicle.rotorcraft`). Every number is a table `{ value, unit, source }`; units are
  checked against the expected ones.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from pilotbdft.vehicle.rotorcraft import (PARAMETERS, gearing_deg_per_rad,
                                          rotorcraft_roll_from_parameters)
from pilotbdft.vehicle.ssfile import load_statespace

__all__ = ["Vehicle", "VehicleError", "OUTPUTS", "load_vehicle", "example_vehicle_path",
           "vehicle_from_parameters"]

OUTPUTS = ("specific_force_lateral", "specific_force_vertical")


class VehicleError(ValueError):
    """A vehicle file that cannot be read or does not make sense."""


@dataclass
class Vehicle:
    """A vehicle for the pilot-vehicle loop.

    Parameters
    ----------
    name : str
        Its name.
    sys : control.StateSpace
        Stick angle -> specific force at the pilot (outputs named in OUTPUTS), at the
        nominal gearing.
    gearing : float
        The nominal gearing the critical gearing is reported in (1 when none is given).
    gearing_unit : str
        Its unit ("x nominal" when none is given).
    parameters : dict
        The parameters of a parametric vehicle (empty otherwise).
    source : str
        Where it came from.

    Examples
    --------
    >>> veh = load_vehicle()
    >>> veh.sys.input_labels
    ['stick_angle']
    """
    name: str
    sys: control.StateSpace
    gearing: float = 1.0
    gearing_unit: str = "x nominal"
    parameters: dict = field(default_factory=dict)
    source: str = ""

    def with_parameters(self, **changes) -> "Vehicle":
        """A parametric vehicle with some parameters changed (e.g. seat_height=0.5)."""
        if not self.parameters:
            raise VehicleError(f"{self.name}: not a parametric vehicle")
        return vehicle_from_parameters({**self.parameters, **changes}, self.name, self.source)

    def freqresp(self, f_hz) -> np.ndarray:
        """Complex response per output (rows) at f_hz, (m/s^2)/rad."""
        A, B, C, D = (np.asarray(M, float) for M in (self.sys.A, self.sys.B, self.sys.C, self.sys.D))
        w = 2 * np.pi * np.atleast_1d(np.asarray(f_hz, float))
        I = np.eye(A.shape[0])
        return np.column_stack([(C @ np.linalg.solve(1j * wi * I - A, B) + D)[:, 0] for wi in w])


def example_vehicle_path() -> Path:
    """The shipped example: hover roll-flap model from public Lynx / UH-60 numbers."""
    return Path(__file__).parent / "data" / "example_hover.toml"


def vehicle_from_parameters(values: dict, name="rotorcraft", source="") -> Vehicle:
    """Parametric rotorcraft from plain SI values (names as in rotorcraft.PARAMETERS)."""
    unknown = set(values) - set(PARAMETERS)
    if unknown:
        raise VehicleError(f"unknown rotorcraft parameter(s) {sorted(unknown)}")
    full = {k: (values[k] if k in values else d) for k, (_, d) in PARAMETERS.items()}
    missing = [k for k, v in full.items() if v is None]
    if missing:
        raise VehicleError(f"missing rotorcraft parameter(s) {missing}")
    sys = rotorcraft_roll_from_parameters(full)
    return Vehicle(name, sys, gearing_deg_per_rad(full["stick_gearing"], full["grip_length"]),
                   "deg cyclic/rad stick", full, source)


def _number(table, key, unit, where, scalar=False):
    item = table.get(key)
    if not isinstance(item, dict) or "value" not in item:
        raise VehicleError(f"{where}: '{key}' must be a table {{ value, unit, source }}")
    if item.get("unit") != unit:
        raise VehicleError(f"{where}: '{key}' must be given in {unit!r}, got {item.get('unit')!r}")
    if not item.get("source"):
        raise VehicleError(f"{where}: '{key}' has no source (or 'assumption: why')")
    value = item["value"]
    if not (_finite(value) and (not scalar or not isinstance(value, list))):
        raise VehicleError(f"{where}: '{key}' value must be a finite number"
                           f"{'' if scalar else ' or a list of them'}, got {value!r:.40}")
    return value


def _finite(value) -> bool:
    """A finite real number, or a (nested) list of them."""
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _complex_list(values):
    """Roots as reals or [re, im] pairs (complex ones must come with their conjugates)."""
    values = values if isinstance(values, list) else [values]
    if any(isinstance(v, list) and len(v) != 2 for v in values):
        raise VehicleError(f"roots are reals or [re, im] pairs, got {values!r:.60}")
    out = np.array([complex(v[0], v[1]) if isinstance(v, list) else complex(v) for v in values])
    if out.size and not np.allclose(np.sort_complex(out), np.sort_complex(np.conj(out))):
        raise VehicleError(f"complex roots must come in conjugate pairs, got {values}")
    return out


def _from_toml(path: Path) -> Vehicle:
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise VehicleError(f"{path.name}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"{path.name}: {exc}") from None
    kind, name = data.get("kind"), data.get("name", path.stem)
    pars = data.get("parameters", {})
    where = f"{path.name} [parameters]"
    if not isinstance(pars, dict):
        raise VehicleError(f"{where}: must be a table of {{ value, unit, source }} entries")
    if kind == "rotorcraft_roll":
        unknown = sorted(set(pars) - set(PARAMETERS))
        if unknown:
            raise VehicleError(f"{where}: unknown parameter(s) {unknown} (known: {list(PARAMETERS)})")
        vals = {k: float(_number(pars, k, PARAMETERS[k][0], where, scalar=True)) for k in pars}
        return vehicle_from_parameters(vals, name, str(path))
    if kind == "transfer_function":
        out = data.get("output", OUTPUTS[0])
        if out not in OUTPUTS:
            raise VehicleError(f"{path.name}: output must be one of {OUTPUTS}, got {out!r}")
        unit = "(m/s^2)/rad"
        if "num" in pars:
            tf = control.tf(_number(pars, "num", unit, where), _number(pars, "den", "1", where))
        else:
            z = _complex_list(_number(pars, "zeros", "rad/s", where))
            p = _complex_list(_number(pars, "poles", "rad/s", where))
            k = float(_number(pars, "gain", unit, where, scalar=True))
            tf = control.tf(np.real(k * np.poly(z)), np.real(np.poly(p)))
        s = control.ss(tf)
        sys = control.ss(s.A, s.B, s.C, s.D, inputs=["stick_angle"], outputs=[out])
        return Vehicle(name, sys, source=str(path))
    raise VehicleError(f"{path.name}: kind must be 'rotorcraft_roll' or 'transfer_function', "
                       f"got {kind!r}")


def _from_statespace(path: Path) -> Vehicle:
    try:
        sys = load_statespace(path)
    except (ValueError, OSError, KeyError) as exc:
        raise VehicleError(f"{path.name}: {exc}") from None
    ins = list(sys.input_labels)
    i = ins.index("stick_angle") if "stick_angle" in ins else 0 if len(ins) == 1 else None
    if i is None:
        raise VehicleError(f"{path.name}: no input named 'stick_angle' among {ins}")
    outs = [o for o in sys.output_labels if o in OUTPUTS] or [sys.output_labels[0]]
    rows = [list(sys.output_labels).index(o) for o in outs]
    names = outs if outs[0] in OUTPUTS else [OUTPUTS[0]]
    sub = control.ss(sys.A, sys.B[:, [i]], sys.C[rows], sys.D[np.ix_(rows, [i])],
                     inputs=["stick_angle"], outputs=names)
    meta = getattr(sys, "meta", {}) or {}
    return Vehicle(meta.get("name", path.stem), sub, float(meta.get("gearing", 1.0)),
                   meta.get("gearing_unit", "x nominal"), source=str(path))


def load_vehicle(path=None) -> Vehicle:
    """A vehicle from a file.

    Parameters
    ----------
    path : path-like, optional
        A `.toml`, `.npz` or `.mat` file (default: the shipped example).

    Returns
    -------
    Vehicle
        The vehicle; VehicleError with one line for a file that cannot be read.

    Examples
    --------
    >>> load_vehicle().gearing_unit
    'deg cyclic/rad stick'
    """
    path = Path(path) if path is not None else example_vehicle_path()
    if not path.exists():
        raise VehicleError(f"vehicle file not found: {path}")
    if path.suffix == ".toml":
        return _from_toml(path)
    if path.suffix in (".npz", ".mat"):
        return _from_statespace(path)
    raise VehicleError(f"{path.name}: vehicle files are .toml, .npz or .mat")
