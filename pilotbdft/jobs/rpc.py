"""Job: pilot-vehicle coupling (PAO) margins per setting, from the linearised pilot and a
vehicle model; writes margins.json / margins.csv, loop.nc, a Nyquist and a Bode plot of the
loop transfer with the margins marked, and the margin against the seat height."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.io.netcdf import udunits
from pilotbdft.jobs._base import PILOT_SETTINGS, Outputs
from pilotbdft.jobs.activations import Activations

__all__ = ["run_rpc", "rpc_map", "MarginOptions", "MARGIN_COLUMNS", "SEAT_HEIGHTS", "margin_units"]

MARGIN_COLUMNS = ["setting", "kp", "alpha", "kv", "stable", "gain_margin", "critical_gearing",
                  "gearing_unit", "nominal_gearing", "critical_frequency_hz", "delay_margin_s",
                  "band_phase_margin_deg", "band_crossover_frequency_hz", "band_delay_margin_s",
                  "phase_margin_all_crossovers_deg", "crossover_frequency_hz",
                  "growth_rate_per_s", "least_damped_frequency_hz", "band_gain_margin",
                  "band_critical_gearing", "band_critical_frequency_hz",
                  "gain_margin_opposite_sign", "muscles_on_kink", "linear_check"]
# the example vehicle's sign (its data file: an assumption, the source does not state it)
SIGN_ASSUMPTION = ("stick right rolls right: positive lateral cyclic gives p > 0; "
                   "gain_margin_opposite_sign is the margin if the vehicle's sign were reversed")
SEAT_HEIGHTS = np.round(np.arange(-0.5, 1.0001, 0.125), 4)   # m, the reference's study range


def _row(setting, m, vehicle, opposite, kinks=(), check="not evaluated"):
    pole, s = m.least_damped_pole, setting
    return {"setting": s.label, "kp": s.kp, "alpha": s.alpha, "kv": s.kv, "stable": m.stable,
            "gain_margin": m.gain_margin, "critical_gearing": m.gain_margin * vehicle.gearing,
            "gearing_unit": vehicle.gearing_unit, "nominal_gearing": vehicle.gearing,
            "critical_frequency_hz": m.critical_frequency_hz, "delay_margin_s": m.delay_margin_s,
            "band_phase_margin_deg": m.band_phase_margin_deg,
            "band_crossover_frequency_hz": m.band_crossover_frequency_hz,
            "band_delay_margin_s": m.band_delay_margin_s,
            "phase_margin_all_crossovers_deg": m.phase_margin_deg,
            "crossover_frequency_hz": m.crossover_frequency_hz,
            "growth_rate_per_s": pole.real, "least_damped_frequency_hz": abs(pole.imag) / (2 * np.pi),
            "band_gain_margin": m.band_gain_margin,
            "band_critical_gearing": m.band_gain_margin * vehicle.gearing,
            "band_critical_frequency_hz": m.band_critical_frequency_hz,
            "gain_margin_opposite_sign": opposite.gain_margin,
            "muscles_on_kink": len(kinks), "linear_check": check}


def margin_units(gearing_unit: str) -> dict:
    """The units map of margins.json: the unit of every number whose key does not name one
    (`io.units.key_unit`). Margins, gearing factors, the setting and counts are pure numbers;
    gearings are in the vehicle's gearing unit ("x nominal", a factor: "1"); the linear
    pilot and its check as `io.units.LINEAR_PILOT_UNITS`.

    Parameters
    ----------
    gearing_unit : str
        The vehicle's `gearing_unit`.

    Returns
    -------
    dict
        Key -> unit (UDUNITS spelling, `io.units.udunits`).

    Examples
    --------
    >>> margin_units("deg cyclic/rad stick")["critical_gearing"], margin_units("x nominal")["nominal_gearing"]
    ('degree/rad', '1')
    """
    from pilotbdft.io.units import LINEAR_PILOT_UNITS
    gearing = "1" if gearing_unit == "x nominal" else udunits(gearing_unit)
    return {**LINEAR_PILOT_UNITS,
            **dict.fromkeys(("gain_margin", "band_gain_margin", "gain_margin_opposite_sign",
                             "gearing_factor", "kp", "alpha", "kv", "muscles_on_kink"), "1"),
            **dict.fromkeys(("critical_gearing", "band_critical_gearing", "nominal_gearing"),
                            gearing)}


def _opposite(L):
    """The loop with the vehicle's sign reversed."""
    import control
    return control.ss(L.A, L.B, -np.asarray(L.C), -np.asarray(L.D))


@dataclass(frozen=True)
class MarginOptions:
    """What is evaluated of each setting's pilot-vehicle loop besides its margins.

    Parameters
    ----------
    freqs : sequence of float, optional
        Frequencies of the loop's frequency response, Hz (default 4000 log-spaced over
        0.02-30 Hz).
    seat_heights : sequence of float or None
        Seat heights, m, of the gain-margin study of a parametric vehicle (None or
        empty: none).
    check : bool
        Compare each setting's linear pilot with harmonic balance at a small amplitude
        (`analysis.linear.pilot.linear_check`, warned about when it differs).

    Examples
    --------
    >>> MarginOptions(seat_heights=None).check
    True
    """
    freqs: tuple | None = None
    seat_heights: tuple | None = tuple(SEAT_HEIGHTS)
    check: bool = True


@recorded("run_rpc")
def run_rpc(params=None, *, vehicle=None, settings=PILOT_SETTINGS, activations=None,
            options=None, out=None, progress=None) -> xr.Dataset:
    """Margins of the pilot-vehicle loop for each setting (sign convention and definitions:
    `analysis.loop.margins`); with `out`, writes margins.json, margins.csv, loop.nc and a Nyquist,
    a Bode and (parametric vehicle) a seat-height plot.

    Parameters
    ----------
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    vehicle : Vehicle, str or Path, optional
        A `vehicle.Vehicle` or a vehicle file (default: the shipped example).
    settings : sequence of Setting
        kp, kv and alpha of each setting (default: the chapter's two settings).
    activations : Activations, optional
        a0 (default: optimised by eq. 59 per setting, kept in the result store of
        `activations.cache`, else of `out`).
    options : MarginOptions, optional
        Loop frequencies, seat heights and the linear check.
    out : str, Path or Outputs, optional
        Folder for the files (`Outputs.plots` off: no figures); default none written.
    progress : object, optional
        Has update(); one step per setting.

    Returns
    -------
    xarray.Dataset
        Margins over setting, the loop's frequency response over (setting, frequency),
        and for a parametric vehicle the margins over seat_height.

    Examples
    --------
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = run_rpc(settings=PILOT_SETTINGS[:1], activations=Activations(a0=0.05),
    ...              options=MarginOptions(freqs=(1.0, 2.0), seat_heights=None, check=False))
    >>> ds["gain_margin"].dims
    ('setting',)
    """
    from pilotbdft.analysis.loop.margins import loop_frequency_response, loop_transfer, margins
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.jobs.linearize import LOOP_PILOT, linear_check_warned, pilot_statespace
    veh, outputs, opt = _vehicle(vehicle), Outputs.of(out), options or MarginOptions()
    folder = None if outputs is None else outputs.folder
    freqs = np.geomspace(0.02, 30.0, 4000) if opt.freqs is None else np.asarray(opt.freqs, float)
    seat_heights = opt.seat_heights
    pm = build_pilot_model(params)
    rows, loops, info, heights = [], [], [], []
    for s in settings:
        P, a0v, origin = pilot_statespace(pm, s, activations, folder, LOOP_PILOT)
        L = loop_transfer(P, veh.sys)
        m = margins(L)
        lp = P.linear_pilot
        chk = linear_check_warned(lp) if opt.check else {"verdict": "not evaluated: not asked for"}
        rows.append(_row(s, m, veh, margins(_opposite(L)), lp.on_kink, chk["verdict"]))
        info.append(dict(rows[-1], a0_origin=origin,
                         boundaries=[{"gearing_factor": k, "frequency_hz": f} for k, f in m.boundaries],
                         least_damped_pole={"real_per_s": m.least_damped_pole.real,
                                            "imag_per_s": m.least_damped_pole.imag},
                         linear_pilot=lp.summary(), check=chk))
        loops.append(loop_frequency_response(L, freqs))
        if veh.parameters and seat_heights is not None and len(seat_heights):
            heights.append([margins(loop_transfer(P, veh.with_parameters(seat_height=float(h)).sys))
                            for h in seat_heights])
        if progress is not None:
            progress.update(1)
    ds = _dataset(rows, np.array(loops), freqs, heights, seat_heights, veh)
    if outputs is not None:
        _write(Path(folder), rows, info, ds, veh, outputs.plots)
    return ds


def _vehicle(vehicle):
    from pilotbdft.vehicle import Vehicle, load_vehicle
    return vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)


def _dataset(rows, loops, freqs, heights, seat_heights, veh) -> xr.Dataset:
    labels = [r["setting"] for r in rows]
    coords = {"setting": labels, "kp": ("setting", [r["kp"] for r in rows], {"units": "1"}),
              "alpha": ("setting", [r["alpha"] for r in rows], {"units": "1"}),
              "frequency": ("frequency", freqs, {"units": "Hz"})}
    var = lambda k, unit, long: ("setting", np.array([r[k] for r in rows], float),
                                 {"units": unit, "long_name": long})
    data = {"gain_margin": var("gain_margin", "1", "gearing factor to the stability boundary"),
            "phase_margin": var("band_phase_margin_deg", "deg", "phase margin at |L| = 1, crossovers in 0.5-30 Hz"),
            "delay_margin": var("delay_margin_s", "s", "smallest loop delay reaching the stability boundary"),
            "critical_gearing": var("critical_gearing", udunits(veh.gearing_unit),
                                    f"critical control gearing ({veh.gearing_unit})"),
            "critical_frequency": var("critical_frequency_hz", "Hz", "frequency of the critical mode"),
            "crossover_frequency": var("crossover_frequency_hz", "Hz", "frequency where |L| = 1 (phase margin)"),
            "band_gain_margin": var("band_gain_margin", "1", "gain margin counting modes in 0.5-30 Hz only"),
            "band_critical_frequency": var("band_critical_frequency_hz", "Hz", "critical frequency in 0.5-30 Hz"),
            "growth_rate": var("growth_rate_per_s", "1/s", "real part of the least damped closed-loop pole"),
            "stable": ("setting", np.array([r["stable"] for r in rows]), {"units": "1", "long_name": "closed loop stable at nominal gearing"}),
            "muscles_on_kink": ("setting", np.array([r["muscles_on_kink"] for r in rows]),
                                {"units": "1", "long_name": "muscles whose reflex sits on a clip bound "
                                 "at the operating point (their describing slope by the kink rule)"}),
            "loop_real": (("setting", "frequency"), loops.real, {"units": "1", "long_name": "Re L(j 2 pi f), L = -P V"}),
            "loop_imag": (("setting", "frequency"), loops.imag, {"units": "1", "long_name": "Im L(j 2 pi f)"})}
    if heights:
        coords["seat_height"] = ("seat_height", np.asarray(seat_heights, float), {"units": "m"})
        data["gain_margin_vs_seat_height"] = (("setting", "seat_height"),
                                              np.array([[m.gain_margin for m in h] for h in heights]),
                                              {"units": "1"})
        data["band_gain_margin_vs_seat_height"] = (("setting", "seat_height"),
                                                   np.array([[m.band_gain_margin for m in h] for h in heights]),
                                                   {"units": "1"})
        data["band_critical_frequency_vs_seat_height"] = (
            ("setting", "seat_height"),
            np.array([[m.band_critical_frequency_hz for m in h] for h in heights]), {"units": "Hz"})
        data["critical_frequency_vs_seat_height"] = (("setting", "seat_height"),
                                                     np.array([[m.critical_frequency_hz for m in h] for h in heights]),
                                                     {"units": "Hz"})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(vehicle=veh.name, nominal_gearing=veh.gearing, gearing_unit=veh.gearing_unit,
                    sign_convention="L = -P V; closed loop 1 + k L = 0, k = gearing / nominal")
    return ds


def _write(out, rows, info, ds, veh, plots):
    from pilotbdft.io.files import atomic_path, write_json
    from pilotbdft.io.provenance import portable_path
    from pilotbdft.vehicle.rotorcraft import PARAMETERS
    out.mkdir(parents=True, exist_ok=True)
    doc = {"vehicle": {"name": veh.name, "source": portable_path(veh.source),
                       "nominal_gearing": veh.gearing,
                       "gearing_unit": veh.gearing_unit, "parameters": veh.parameters,
                       "units": {k: PARAMETERS[k][0] for k in veh.parameters if k in PARAMETERS}},
           "conventions": ds.attrs["sign_convention"] + "; gain_margin < 1: unstable at nominal "
                          "gearing (the factor it must shrink by); phase margin negative: a phase "
                          "lead of that size reaches -1",
           "sign_assumption": SIGN_ASSUMPTION,
           "units": margin_units(veh.gearing_unit),
           "phase_margin_note": "phase_margin_all_crossovers_deg includes the crossover at the "
                                "vehicle's slow hover mode; band_phase_margin_deg counts "
                                "crossovers in 0.5-30 Hz (the PAO band) only",
           "muscles_on_kink": "muscles whose reflex (eq. 57) sits on a clip bound at the "
                              "operating point get their small-amplitude describing slope "
                              "(analysis.linear.pilot, linear_pilot.kink_slopes); "
                              "`check` compares the linear pilot with harmonic balance",
           "settings": info}
    write_json(out / "margins.json", doc)   # strict JSON: inf/nan as null
    with atomic_path(out / "margins.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=MARGIN_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    from pilotbdft.io.writers import write
    write(ds, out / "loop.nc")
    if plots:
        from pilotbdft.plotting.rpc import loop_bode, nyquist, seat_height_margins
        nyquist(ds, out / "nyquist.png")
        loop_bode(ds, out / "bode.png")
        if "seat_height" in ds.coords:
            seat_height_margins(ds, out / "seat_height.png",
                                nominal=veh.parameters.get("seat_height"))


@recorded("rpc_map")
def rpc_map(params=None, *, vehicle=None, kps=(0.0, 0.5, 1.25), alphas=(1.0, 3.0, 5.0), kv=0.0,
            activations=None, out=None, progress=None) -> xr.Dataset:
    """The designer's view: gain margin (all modes and PAO band), critical gearing and
    critical frequency over a (kp, alpha) grid; with `out`, writes margin_map.nc and
    margin_map.png.

    Parameters
    ----------
    params, vehicle : optional
        The pilot data and the vehicle, as in `run_rpc`.
    kps, alphas : sequence of float
        The grid's reflex gains and stiffness-damping factors.
    kv : float
        Reflex gain on lengthening speed, every cell.
    activations, out : optional
        As in `run_rpc`, per cell of the grid.
    progress : object, optional
        Has update(); one step per cell.

    Returns
    -------
    xarray.Dataset
        gain_margin, band_gain_margin, critical_gearing and critical_frequency over
        (kp, alpha).

    Examples
    --------
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = rpc_map(kps=(0.5,), alphas=(1.0,), activations=Activations(a0=0.05))
    >>> ds["gain_margin"].dims
    ('kp', 'alpha')
    """
    from pilotbdft.analysis.loop.margins import loop_transfer, margins
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.jobs.linearize import LOOP_PILOT, pilot_statespace
    veh, outputs, act = _vehicle(vehicle), Outputs.of(out), activations or Activations()
    folder = None if outputs is None else outputs.folder
    pm = build_pilot_model(params)
    shape = (len(kps), len(alphas))
    gm, bgm, fc = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    for i, kp in enumerate(kps):
        for j, alpha in enumerate(alphas):
            P, _, _ = pilot_statespace(pm, Setting(kp, kv, alpha), act, folder, LOOP_PILOT)
            m = margins(loop_transfer(P, veh.sys))
            gm[i, j], bgm[i, j], fc[i, j] = m.gain_margin, m.band_gain_margin, m.critical_frequency_hz
            if progress is not None:
                progress.update(1)
    dims = ("kp", "alpha")
    ds = xr.Dataset({"gain_margin": (dims, gm, {"units": "1"}),
                     "band_gain_margin": (dims, bgm, {"units": "1", "long_name": "gain margin, modes in 0.5-30 Hz"}),
                     "critical_gearing": (dims, gm * veh.gearing, {"units": udunits(veh.gearing_unit),
                                                                   "long_name": f"critical control gearing ({veh.gearing_unit})"}),
                     "critical_frequency": (dims, fc, {"units": "Hz"})},
                    coords={"kp": ("kp", np.asarray(kps, float), {"units": "1"}),
                            "alpha": ("alpha", np.asarray(alphas, float), {"units": "1"})})
    ds.attrs.update(vehicle=veh.name, nominal_gearing=veh.gearing, gearing_unit=veh.gearing_unit,
                    a0=str(act.a0) if act.a0 is not None else "optimised per setting (eq. 59)")
    if outputs is not None:
        from pilotbdft.io.writers import write
        write(ds, Path(folder) / "margin_map.nc")
        if outputs.plots:
            from pilotbdft.plotting.rpc import margin_map
            margin_map(ds, Path(folder) / "margin_map.png")
    return ds
