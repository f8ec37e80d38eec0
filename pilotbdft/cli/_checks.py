"""The command line's lowest layer: the user-error type and the checks of single options
(numbers within stated ranges, output paths). Every other command-line module builds on it."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["UserError", "RANGES", "checked", "floats", "checked_list", "out_folder", "out_file"]

# option -> (low, high, low open?, why the bounds); every number a user gives is checked
RANGES = {
    "kp": (0.0, 20.0, False, "reflex gain on stretch (eq. 57): the chapter's tasks use 0-1.25; "
                             "beyond 20 the reflex loop is too stiff to integrate"),
    "kv": (0.0, 20.0, False, "reflex gain on lengthening speed (eq. 57), as kp"),
    "alpha": (0.0, 100.0, True, "factor on joint stiffness and damping: the chapter uses 1-5"),
    "amplitude": (0.0, 100.0, True, "lateral acceleration, m/s^2 (100 m/s^2 is about 10 g)"),
    "tol": (1e-6, 0.5, False, "steady-state tolerance: below 1e-6 the integrator's own "
                              "relative error (1e-6) cannot meet it"),
    "duration": (0.0, 1e9, True, "simulated time, s; long runs are also held to the memory "
                                 "budget"),
    "horizon": (0.0, 60.0, True, "free-response horizon T of eq. (59), s: the chapter's "
                                 "optimiser uses a few seconds"),
    "starts": (1, 50, False, "optimiser starts"),
    "max_cycles": (8, 20000, False, "excitation cycles per frequency before giving up on a "
                                    "steady state (the first 8 are never analysed)"),
    "stick_angle0": (-0.5, 0.5, False, "initial stick angle, rad (about +-29 deg)"),
    "accel_amplitude": (0.0, 100.0, False, "lateral acceleration, m/s^2"),
    "accel_freq": (0.0, 100.0, True, "excitation frequency, Hz"),
    "a0": (0.0, 1.0, False, "muscle activation"),
    "max_evaluations": (1, 100000, False, "model evaluations of the fit's refinement"),
    "gain_sigma": (0.0, 10.0, True, "standard deviation of ln gain (0.05 = 5 %)"),
    "phase_sigma": (0.0, 180.0, True, "standard deviation of the phase, deg"),
    "max_hz": (0.0, 1e6, True, "highest mode kept by modal reduction, Hz"),
    "cv": (0.0, 2.0, False, "log-normal sigma; assumption: beyond 2 (a factor e^2 = 7.4 per "
                            "standard deviation) the sampled pilots leave any physiological range"),
}


class UserError(Exception):
    """A mistake in the user's input: reported as one line, exit code 2."""


def checked(value, name, option=None):
    """value if it is a finite number within RANGES[name], else a one-line UserError."""
    lo, hi, lo_open, why = RANGES[name]
    opt = option or "--" + name.replace("_", "-")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{opt}: expected a number, got '{value}'") from None
    if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        bracket = "(" if lo_open else "["
        shown = value if isinstance(value, str) else f"{v:g}"
        raise UserError(f"{opt} {shown}: must lie in {bracket}{lo:g}, {hi:g}] ({why})")
    return type(lo)(v) if isinstance(lo, int) else v


def floats(text, name):
    """Parse "0.5" or "0,0.5,1.25" into finite floats, naming the option on error."""
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--{name}: expected a number or a comma list, got '{text}'") from None
    if not vals or not all(np.isfinite(vals)):
        raise UserError(f"--{name}: expected finite numbers, got '{text}'")
    return vals


def checked_list(text, name):
    """A comma list of numbers, each within RANGES[name]."""
    return [checked(v, name) for v in floats(text, name)]


def out_folder(path, option="--out") -> Path:
    """The output folder, refused at once (not after minutes of work) if unusable."""
    from pilotbdft.jobs._base import JobError, output_dir
    try:
        return output_dir(path, option)
    except JobError as exc:
        raise UserError(str(exc)) from None


def out_file(path, option="--out", suffixes=None) -> Path:
    """An output file path: not a folder, a known suffix, a writable parent folder."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    if suffixes and path.suffix.lower() not in suffixes:
        raise UserError(f"{option} {path}: unsupported file type '{path.suffix}' "
                        f"(use {', '.join(suffixes)})")
    out_folder(path.parent if str(path.parent) else ".", option)
    return path
