"""Checks of every command's inputs before any work, one place per kind of input: the
output path, the input files (model, vehicle, measured BDFT, a0; through
`pilotbdft.io.files.read_document`), the options that belong together, and the model's
posture and lengths against sourced ranges. Each refusal is one line (`UserError`)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pilotbdft.cli._checks import UserError, out_file, out_folder

__all__ = ["check_inputs", "check_model", "MOBL_RANGES_DEG", "SEGMENT_RANGES_M",
           "STICK_RANGE_M", "at_least", "mobl_coordinates"]

# MoBL-ARMS 4.1 coordinate ranges, deg, read from <Coordinate><range> (radians) of
# reference/opensim/MOBL_ARMS_41.osim (Saul et al. 2015; the file's elv_angle -1.65806 to
# 2.26893, shoulder_elv 0 to 3.14159, shoulder_rot -1.57080 to 2.09440, elbow_flexion 0 to
# 2.26893 rad; all four clamped="true"). tests/test_cli_validation.py reads the file again.
MOBL_RANGES_DEG = {"elv_angle": (-95.0, 130.0), "shoulder_elv": (0.0, 180.0),
                   "shoulder_rot": (-90.0, 120.0), "elbow_flexion": (0.0, 130.0)}


def _segment_range(ratio_f, ratio_m, sd_ratio):
    """(low, high) m of a joint-centre length over the ANSUR II statures, widened by 4 SD
    of the individual segment/stature ratio."""
    lo, hi = _STATURE_MM[0] * ratio_f / 1000, _STATURE_MM[1] * ratio_m / 1000
    return lo * (1 - 4 * sd_ratio), hi * (1 + 4 * sd_ratio)


# reference/pilot-anthropometry.md: section 1, ANSUR II stature min-max, women 1409 mm, men
# 1993 mm; section 3.1, de Leva (1996) joint-centre lengths (upper arm SJC-EJC 275.1 mm F /
# 281.7 mm M, forearm EJC-WJC 264.3 / 268.9 mm) at his reference statures 1.735 m F /
# 1.741 m M; section 2.2, the relative SD of the ANSUR segment/stature ratio (acromion-
# radiale 0.0065/0.1911 = 3.4 %, radiale-stylion 0.0068/0.1482 = 4.6 %, the larger sex).
# assumption: the extremes of stature times de Leva's ratios, widened by 4 of those SDs, so
# that a long- or short-armed pilot at either end of the survey passes (landmark lengths
# and joint-centre lengths differ, section 2.1; no sourced offset).
_STATURE_MM = (1409.0, 1993.0)
SEGMENT_RANGES_M = {
    "upper arm (shoulder to elbow centre)": _segment_range(275.1 / 1735, 281.7 / 1741, 0.0065 / 0.1911),
    "forearm (elbow to wrist centre)": _segment_range(264.3 / 1735, 268.9 / 1741, 0.0068 / 0.1482),
}
# assumption: no sourced cyclic length (pilot-anthropometry.md, open items: the grip point;
# the data file's 0.5 m is itself an assumption). Below 0.2 m it is a side-stick, which the
# stick's spring and force gradient do not describe; above 1.0 m its pivot lies below the
# cockpit floor of a seated pilot (the default 0.5 m already puts it near the floor).
STICK_RANGE_M = (0.2, 1.0)
# assumption: a muscle point lies within 1 m plus the stick's length of the origin of its
# frame (the airframe origin is on the midline near the shoulder, the others are joint
# centres, but points on the hand are given from the stick's pivot); the points of the
# bundled pilot and of both MoBL-ARMS 4.1 imports lie within 0.52 m of theirs
MUSCLE_POINT_M = 1.0


def mobl_coordinates(R_humerus) -> dict:
    """The MoBL-ARMS shoulder coordinates (deg) of a humerus orientation (airframe = thorax
    frame <- humerus frame): R = Ry(elv_angle) Rx(-shoulder_elv) Ry(shoulder_rot), the
    Y-X-Y sequence of the MoBL shoulder (its axes are within 4 deg of y, -x, y). At
    shoulder_elv 0 only elv_angle + shoulder_rot is defined: both are None then.

    Parameters
    ----------
    R_humerus : (3, 3) array
        Rotation matrix, airframe <- humerus.

    Returns
    -------
    dict
        elv_angle, shoulder_elv, shoulder_rot in deg.

    Examples
    --------
    >>> c = lambda a: np.cos(np.radians(a)); s = lambda a: np.sin(np.radians(a))
    >>> Rx = np.array([[1, 0, 0], [0, c(-40), -s(-40)], [0, s(-40), c(-40)]])
    >>> {k: round(v, 6) + 0.0 for k, v in mobl_coordinates(Rx).items()}   # abduction 40 deg
    {'elv_angle': 0.0, 'shoulder_elv': 40.0, 'shoulder_rot': 0.0}
    """
    R = np.asarray(R_humerus, float)
    elv = math.degrees(math.acos(float(np.clip(R[1, 1], -1.0, 1.0))))
    if math.sin(math.radians(elv)) < 1e-9:
        return {"elv_angle": None, "shoulder_elv": elv, "shoulder_rot": None}
    return {"elv_angle": math.degrees(math.atan2(-R[0, 1], -R[2, 1])), "shoulder_elv": elv,
            "shoulder_rot": math.degrees(math.atan2(-R[1, 0], R[1, 2]))}


def check_model(params):
    """Refuse, in one line, a model whose posture lies outside the MoBL-ARMS joint ranges or
    whose segment or stick lengths lie outside the anthropometric ranges."""
    posture = getattr(params, "posture", None)
    if posture is None:
        return
    where = f"model file {params.path}"
    given = {k: math.degrees(float(v)) for k, v in (posture.angles or {}).items()}
    coords = {**mobl_coordinates(posture.R_humerus), "elbow_flexion": given.get("elbow_flexion")}
    for name, (lo, hi) in MOBL_RANGES_DEG.items():
        v = coords[name]
        if v is not None and not lo - 1e-9 <= v <= hi + 1e-9:
            shown = ", ".join(f"{k} {given[k]:g}" for k in given if k != "elbow_flexion")
            what = f"posture.elbow_flexion = {v:g} deg" if name == "elbow_flexion" else \
                f"posture ({shown} deg) gives MoBL {name} = {v:.1f} deg"
            raise UserError(f"{where}: {what}, outside the joint range {lo:g} to {hi:g} deg "
                            "(MoBL-ARMS 4.1 coordinate ranges, MOBL_ARMS_41.osim)")
    ends = {"upper arm (shoulder to elbow centre)": (posture.shoulder, posture.elbow),
            "forearm (elbow to wrist centre)": (posture.elbow, posture.wrist)}
    for name, (a, b) in ends.items():
        length, (lo, hi) = float(np.linalg.norm(np.subtract(b, a))), SEGMENT_RANGES_M[name]
        if not lo <= length <= hi:
            raise UserError(f"{where}: {name} {length:.3f} m, outside {lo:.3f} to {hi:.3f} m "
                            "(ANSUR II statures x de Leva 1996 proportions, pilot-anthropometry.md)")
    length, (lo, hi) = float(params.stick.length), STICK_RANGE_M
    if not lo <= length <= hi:
        raise UserError(f"{where}: stick.length {length:g} m, outside {lo:g} to {hi:g} m "
                        "(a centre cyclic; assumption, see cli/_inputs.py)")
    for mu in getattr(params, "muscles", ()):
        for end in ("origin", "insertion"):
            reach = float(np.max(np.abs(getattr(mu, end))))   # no overflow, unlike a norm
            if not reach <= MUSCLE_POINT_M + length:
                raise UserError(f"{where}: muscle {mu.label} {end} has a coordinate of "
                                f"{reach:.3g} m, beyond {MUSCLE_POINT_M + length:g} m from the "
                                "origin of its frame (assumption, see cli/_inputs.py)")


def at_least(value, option, low, what=""):
    """An integer option that must be >= `low`, else one line."""
    if value is None or value >= low:
        return value
    raise UserError(f"{option} {value}: must be >= {low}{f' ({what})' if what else ''}")


# --out of the commands that write one file; every other --out is a folder
_FILE_OUT = {("model", "export"): (".json", ".xml", ".mjcf"), ("model", "scale"): (".toml",),
             ("curves", None): (".png", ".svg", ".pdf"),
             ("graph", None): (".dot", ".gv", ".svg", ".png", ".pdf", "")}


def _check_out(args):
    out = getattr(args, "out", None)
    if not isinstance(out, str):
        return
    key = (args.command, getattr(args, "action", None))
    if key in _FILE_OUT:
        suffixes = _FILE_OUT[key]
        if key == ("model", "export"):
            suffixes = (".json",) if args.format == "json" else (".xml", ".mjcf")
        out_file(out, "--out", suffixes)
    else:
        out_folder(out)
    if getattr(args, "cache", None):
        out_folder(args.cache, "--cache")


def _check_files(args):
    """Each input file read once by the shared reader: kind, encoding, JSON/TOML shape."""
    from pilotbdft.io.files import InputFileError, read_document, read_text
    try:
        model = getattr(args, "model", None)
        if isinstance(model, str) and Path(model).suffix.lower() in (".json", ".toml"):
            read_document(model, "--model")
        elif isinstance(model, str) and Path(model).suffix.lower() == ".osim":
            read_text(model, "--model")
        vehicle = getattr(args, "vehicle", None)
        if isinstance(vehicle, str) and Path(vehicle).suffix.lower() == ".toml":
            read_document(vehicle, "--vehicle", keys=("kind",))
        if isinstance(getattr(args, "measured", None), str):
            _unique_rows(read_text(args.measured, "--measured", (".csv", ".txt")),
                         f"--measured {args.measured}",
                         ("frequency_hz", "task"), "frequency")
        a0 = getattr(args, "a0", None)
        if isinstance(a0, str) and Path(a0).exists():
            if Path(a0).suffix.lower() == ".json":
                _unique_names(read_text(a0, "--a0"), f"--a0 {a0}")
            else:
                _unique_rows(read_text(a0, "--a0"), f"--a0 {a0}", ("muscle",), "muscle")
    except InputFileError as exc:
        raise UserError(str(exc)) from None


def _unique_rows(text, where, key, what):
    """Refuse a CSV whose rows repeat the same `key` columns (a muscle, or a frequency of
    one task): which row would count is not defined."""
    import csv
    import io
    reader = csv.DictReader(io.StringIO(text))
    if not reader.fieldnames or key[0] not in reader.fieldnames:
        return   # the command's own reader names the missing column
    seen = {}
    for line, row in enumerate(reader, start=2):
        k = tuple(_same(row.get(c)) for c in key)
        if k in seen:
            raise UserError(f"{where}: line {line} repeats the {what} {row.get(key[0])!s:.40} of "
                            f"line {seen[k]}; give each {what} once")
        seen[k] = line


def _unique_names(text, where):
    """Refuse an a0 JSON that names a muscle twice (as a key, or in "labels"); the
    command's own reader checks the rest."""
    import json

    def pairs(items):
        keys = [k for k, _ in items]
        for k in keys:
            if keys.count(k) > 1:
                raise UserError(f"{where}: muscle {k!s:.40} is given {keys.count(k)} times; "
                                "give each muscle once")
        return dict(items)
    try:
        doc = json.loads(text, object_pairs_hook=pairs)
    except (ValueError, RecursionError):
        return   # the command's reader reports invalid JSON
    labels = doc.get("labels") if isinstance(doc, dict) else None
    if isinstance(labels, list):
        pairs([(str(k), None) for k in labels])


def _same(cell):
    """A cell as compared for repeats: numbers by value (1 and 1.0 are one frequency)."""
    text = (cell or "").strip()
    try:
        return float(text)
    except ValueError:
        return text


def _check_empty(args):
    """An empty path is no path: Path("") is the working folder."""
    for opt in ("model", "vehicle", "measured", "out", "cache"):
        value = getattr(args, opt, None)
        if isinstance(value, str) and not value.strip():
            raise UserError(f"--{opt}: empty; give a {'folder' if opt in ('out', 'cache') else 'file'}"
                            " name")


def _check_combinations(args):
    if getattr(args, "no_muscles", False) and getattr(args, "a0", None) is not None:
        raise UserError(f"--a0 {args.a0}: not with --no-muscles (the passive system has no "
                        "muscles to activate); drop one of them")


def check_inputs(args):
    """Check the inputs every command shares, before any work: the output path, the input
    files and the options that exclude each other (each command checks its own ranges).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    None
        Raises `UserError` (one line) for the first bad input.

    Examples
    --------
    >>> import argparse
    >>> try:
    ...     check_inputs(argparse.Namespace(command="bdft", no_muscles=True, a0="0.05"))
    ... except UserError as exc:
    ...     print(exc)
    --a0 0.05: not with --no-muscles (the passive system has no muscles to activate); drop one of them
    """
    _check_empty(args)
    _check_combinations(args)
    _check_files(args)
    _check_out(args)
