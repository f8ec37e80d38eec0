"""The one table of the units pilotbdft writes into its result files (netCDF, Zarr, JSON).

``UNITS`` maps each unit, spelled as UDUNITS-2 parses it, to its meaning, its expression in
SI base units and the factor that converts one of it into that expression. The writers spell
every ``units`` attribute (and every value of a JSON ``units`` map) through `udunits`, and
`tests/test_units.py` parses every entry with UDUNITS (cf-units) and checks the factor;
`tests/test_validators.py` checks that every unit found in the files the commands write is
a key of this table.

The factors are the definitions of the SI units and of the units accepted for use with
them (BIPM, *The International System of Units*, 9th edition, 2019, Tables 2, 4 and 8):
1 degree = pi/180 rad, 1 Hz = 1 s^-1, 1 N = 1 kg m s^-2, 1 J = 1 N m, 1 W = 1 J s^-1; the
radian is a derived unit of value 1 (m/m), so "rad" reduces to "1" and "degree/rad" to pi/180.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

__all__ = ["UnitEntry", "UNITS", "ALIASES", "SOURCE", "COST_UNITS", "KEY_SUFFIXES",
           "LINEAR_PILOT_UNITS",
           "udunits", "udunits_map", "key_unit"]

SOURCE = ("BIPM, The International System of Units (SI Brochure), 9th ed. 2019, Tables 2, "
          "4 and 8; spellings as UDUNITS-2 parses them")


@dataclass(frozen=True)
class UnitEntry:
    """One unit of the table.

    Parameters
    ----------
    meaning : str
        What it measures in pilotbdft's files.
    si : str
        The same quantity in SI base units (UDUNITS spelling; "1" for a pure number).
    factor : float
        How many ``si`` one of this unit is (unitless; SI definitions, see `SOURCE`).

    Examples
    --------
    >>> UNITS["degree"].factor == math.pi / 180
    True
    """
    meaning: str
    si: str
    factor: float = 1.0


UNITS: dict[str, UnitEntry] = {
    "1": UnitEntry("a pure number: ratio, gain factor, share, count, index or flag", "1"),
    "%": UnitEntry("percent (harmonic distortion, of the fundamental)", "1", 0.01),
    "s": UnitEntry("second: time, delay margin, wall time", "s"),
    "ms": UnitEntry("millisecond: a fitted measurement delay", "s", 1e-3),
    "s since 1970-01-01 00:00:00": UnitEntry("second since the Unix epoch: the CF time "
                                             "coordinate of a simulation (t = 0 at the epoch)", "s"),
    "Hz": UnitEntry("hertz: excitation, resonance or crossover frequency", "s-1"),
    "1/s": UnitEntry("per second: growth rate (real part of a pole)", "s-1"),
    "m": UnitEntry("metre: length, stature, seat height", "m"),
    "m/s": UnitEntry("metre per second: velocity", "m s-1"),
    "m/s^2": UnitEntry("metre per second squared: airframe acceleration amplitude", "m s-2"),
    "rad": UnitEntry("radian: stick angle, joint angle, RMS residual, spectrum amplitude", "1"),
    "degree": UnitEntry("degree of arc: phase, phase margin", "rad", math.pi / 180),
    "degree/rad": UnitEntry("degree of cyclic per radian of stick: stick gearing", "1",
                            math.pi / 180),
    "rad/s": UnitEntry("radian per second: angular velocity", "s-1"),
    # the units of the parametric vehicle's data file (vehicle.rotorcraft.PARAMETERS) that
    # margins.json repeats; 1 in = 0.0254 m (international inch, 1959; vehicle.rotorcraft.INCH)
    "rad/(s*m)": UnitEntry("radian per second per metre: roll acceleration per lateral "
                           "speed (L_v)", "m-1 s-1"),
    "rad/s^2/degree": UnitEntry("radian per second squared per degree of cyclic: roll "
                                "control derivative (L_delta)", "s-2", 180 / math.pi),
    "m/s^2/degree": UnitEntry("metre per second squared per degree of cyclic: side-force "
                              "control derivative (Y_delta)", "m s-2", 180 / math.pi),
    "degree/in": UnitEntry("degree of cyclic per inch of stick travel: stick gearing",
                           "m-1", math.pi / 180 / 0.0254),
    "rad/(m/s^2)": UnitEntry("radian of stick per metre per second squared of lateral "
                             "acceleration: the BDFT gain", "s2 m-1"),
    "rad^2": UnitEntry("radian squared: variance of the stick angle", "1"),
    "rad^2*s": UnitEntry("radian squared second: the activation cost J of eq. (59) and its "
                         "two terms with the SI weights (`COST_UNITS`)", "s"),
    "rad^2/J^2": UnitEntry("radian squared per joule squared: the weight p of the work "
                           "term of J in the SI scaling (assumption, as `COST_UNITS`)",
                           "kg-2 m-4 s4"),
    "rad/N": UnitEntry("radian of stick per newton of grip force: admittance gain",
                       "kg-1 m-1 s2"),
    "kg": UnitEntry("kilogram: mass", "kg"),
    "kg*m^2": UnitEntry("kilogram metre squared: moment of inertia", "kg m2"),
    "kg*m/s": UnitEntry("kilogram metre per second: momentum", "kg m s-1"),
    "N": UnitEntry("newton: force, muscle tension", "kg m s-2"),
    "N^2": UnitEntry("newton squared: variance of the grip force", "kg2 m2 s-4"),
    "N/m": UnitEntry("newton per metre: translational stiffness", "kg s-2"),
    "N*s/m": UnitEntry("newton second per metre: translational damping", "kg s-1"),
    "N*m": UnitEntry("newton metre: torque", "kg m2 s-2"),
    "N*m/rad": UnitEntry("newton metre per radian: rotational stiffness", "kg m2 s-2"),
    "N*m*s/rad": UnitEntry("newton metre second per radian: rotational damping", "kg m2 s-1"),
    "N*m*s": UnitEntry("newton metre second: angular momentum", "kg m2 s-1"),
    "J": UnitEntry("joule: energy, muscle work", "kg m2 s-2"),
    "W": UnitEntry("watt: power", "kg m2 s-3"),
}

# the unit of the activation cost J of eq. (59), J = int |x - x_d|^2 + (sum_i W_i)^2 dt, and
# of its weighted terms, per cost scaling (analysis.activations.graph.cost_weights).
# "si": the posture term is in rad^2 s; assumption: the chapter's "weights set to 1" gives
# q = 1 and p = 1 rad^2 J^-2, so the work term (J^2 s) is counted in the posture term's unit.
# "normalised": each term divided by the square of its scale (rad, J), so J is in seconds.
COST_UNITS: dict[str, str] = {"si": "rad^2*s", "normalised": "s"}

# the numbers of a linear pilot's summary and of its check against harmonic balance
# (analysis.linear.pilot), for a JSON ``units`` map; the clip and kink slopes are
# d(clipped a)/d(a), a pure number; the largest state rate is, as in bdft.nc's
# equilibrium_max_rate, over states of several units (assumption: stated as "1")
LINEAR_PILOT_UNITS: dict[str, str] = {
    "gain_linear": "rad/(m/s^2)", "gain_nonlinear": "rad/(m/s^2)", "phase_linear": "degree",
    "phase_nonlinear": "degree", "gain_relative_difference": "1",
    "max_gain_relative_difference": "1", "clip_slopes": "1", "kink_slopes": "1",
    "largest_state_rate": "1"}

# the unit a JSON key names by its ending (results.md: "by key name"), longest ending first
KEY_SUFFIXES: dict[str, str] = {
    "_rad_per_mps2": "rad/(m/s^2)", "_rad_per_N": "rad/N", "_per_s": "1/s",
    "_mps2": "m/s^2", "_rad2": "rad^2", "_N2": "N^2", "_hz": "Hz", "_pct": "%",
    "_deg": "degree", "_rad": "rad", "_kg": "kg", "_N": "N", "_ms": "ms", "_m": "m",
    "_s": "s"}

# spellings the producers use that UDUNITS does not parse -> the table's spelling
ALIASES: dict[str, str] = {"deg": "degree", "-": "1", "": "1"}
_WORDS = re.compile(r"\s+(cyclic|stick|collective|pedal)\b")


def udunits(unit: str) -> str:
    """``unit`` spelled as UDUNITS parses it (and as `UNITS` lists it): ``deg`` as
    ``degree``, ``-`` and ``""`` as ``1``; the words naming what is measured
    (``deg cyclic/rad stick``) dropped. Other spellings are returned as they are.

    Parameters
    ----------
    unit : str
        A unit as the producers spell it.

    Returns
    -------
    str
        The UDUNITS spelling.

    Examples
    --------
    >>> udunits("deg"), udunits("deg cyclic/rad stick"), udunits("1/s")
    ('degree', 'degree/rad', '1/s')
    """
    if unit in ALIASES:
        return ALIASES[unit]
    unit = _WORDS.sub("", unit)
    return re.sub(r"\bdeg\b", "degree", unit)


def udunits_map(doc):
    """``doc`` (a JSON document) with the values of every ``units`` entry (a unit or a
    map of units) and of every ``unit`` entry spelled by `udunits`; other values (such as
    a ``gearing_unit`` that describes the gearing in words) are left as they are.

    Parameters
    ----------
    doc : object
        Nested dicts and lists.

    Returns
    -------
    object
        A copy with the units respelled.

    Examples
    --------
    >>> udunits_map({"phase_deg": 3.0, "units": {"phase_deg": "deg"}})
    {'phase_deg': 3.0, 'units': {'phase_deg': 'degree'}}
    """
    if isinstance(doc, dict):
        out = {}
        for k, v in doc.items():
            if k in ("units", "unit") and isinstance(v, str):
                out[k] = udunits(v)
            elif k == "units" and isinstance(v, dict):
                out[k] = {n: udunits(u) if isinstance(u, str) else udunits_map(u)
                          for n, u in v.items()}
            else:
                out[k] = udunits_map(v)
        return out
    if isinstance(doc, (list, tuple)):
        return [udunits_map(v) for v in doc]
    return doc


def key_unit(key: str) -> str | None:
    """The unit a JSON key names by its ending (`KEY_SUFFIXES`: ``peak_hz`` in Hz,
    ``phase_deg`` in degree), or None when its ending names none.

    Parameters
    ----------
    key : str
        A key of a JSON document.

    Returns
    -------
    str or None
        The unit (a key of `UNITS`).

    Examples
    --------
    >>> key_unit("frequency_hz"), key_unit("gain_rad_per_mps2"), key_unit("growth_rate_per_s")
    ('Hz', 'rad/(m/s^2)', '1/s')
    >>> key_unit("cost") is None
    True
    """
    for suffix, unit in KEY_SUFFIXES.items():
        if key.endswith(suffix):
            return unit
    return None
