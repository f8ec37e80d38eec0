"""Job: amplitude dependence of the pilot-vehicle loop. The pilot's describing function from
nonlinear sweeps at several lateral amplitudes, the first-harmonic balance of the closed
loop per amplitude, and the predicted limit cycles at chosen gearings (`analysis.loop.describing`;
lateral channel only). Writes describing.nc, limit_cycles.json and describing.png."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.io.files import json_ready
from pilotbdft.jobs._base import Outputs

__all__ = ["rpc_describing", "DescribingOptions", "AMPLITUDES"]

AMPLITUDES = (0.05, 0.3, 1.0, 2.0, 4.0, 8.0)   # m/s^2, lateral specific force


def _linear(pm, setting, activations, veh, cache):
    """(linear margins, a0, its origin) of the setting."""
    from pilotbdft.analysis.loop.margins import loop_transfer, margins
    from pilotbdft.jobs.linearize import LOOP_PILOT, pilot_statespace
    P, a0v, origin = pilot_statespace(pm, setting, activations, cache, LOOP_PILOT)
    return margins(loop_transfer(P, veh.sys)), a0v, origin


def _departure(amplitudes, k, k_lin, stick, rel):
    """First amplitude whose balance gearing differs from the linear one by more than `rel`
    (relative): the amplitude from which the linear margin no longer holds to that rule."""
    for a, ka, th in zip(amplitudes, k, stick):
        if np.isfinite(ka) and abs(ka - k_lin) > rel * k_lin:
            return {"amplitude_mps2": float(a), "stick_amplitude_rad": float(th),
                    "gearing_factor": float(ka), "rule": f"|k_A - k_linear| > {rel:g} k_linear"}
    return None


@dataclass(frozen=True)
class DescribingOptions:
    """The amplitudes, frequencies and gearings of a describing-function study.

    Parameters
    ----------
    amplitudes : sequence of float
        Lateral specific-force amplitudes of the nonlinear sweeps, m/s^2.
    freqs : sequence of float, optional
        Sweep frequencies, Hz; they must bracket the balance (default 9 points over
        0.75-1.25 x the linear critical frequency).
    gearings : sequence of float, optional
        Gearing factors (x nominal) whose limit cycles are predicted (default 1, and 1.1
        and 1.3 x the linear gain margin).
    departure : float
        Relative difference of the balance gearing from the linear one that marks the
        amplitude where the linear margin stops holding.
    closed_loop : bool
        Also solve, by harmonic balance of the closed loop (`analysis.loop.closed`: the
        vehicle feeds back the stick's mean and harmonics too), the balance gearing at each
        amplitude and each predicted limit cycle, and check each cycle on the coupled time
        simulation started on its orbit.
    coupled_periods : int
        Periods of that check.
    from_rest_s : float
        With `closed_loop`, also simulate the coupled loop this long (s) from the
        equilibrium with the stick displaced by 0.01 rad, and report where it goes
        (0: not run).

    Examples
    --------
    >>> DescribingOptions(amplitudes=(1.0, 4.0)).departure
    0.01
    """
    amplitudes: tuple = AMPLITUDES
    freqs: tuple | None = None
    gearings: tuple | None = None
    departure: float = 0.01
    closed_loop: bool = False
    coupled_periods: int = 20
    from_rest_s: float = 0.0


@recorded("rpc_describing")
def rpc_describing(params=None, *, vehicle=None, setting=None, activations=None, options=None,
                   out=None, progress=None) -> xr.Dataset:
    """Amplitude dependence of the pilot-vehicle loop at one setting.

    The describing function N(A, f) of the pilot from nonlinear sweeps, the balance
    gearing factor k_A and frequency per amplitude, and the limit cycles at each gearing
    factor; with `out`, writes describing.nc, limit_cycles.json and describing.png.

    Parameters
    ----------
    params, vehicle, activations : optional
        The pilot data, the vehicle and the activations, as in `jobs.rpc.run_rpc`.
    setting : Setting, optional
        kp, kv and alpha (default ``Setting()``: kp 0.5, kv 0, alpha 1).
    options : DescribingOptions, optional
        Amplitudes, frequencies, gearings and the departure rule.
    out : str, Path or Outputs, optional
        Folder for the files (`Outputs.plots` off: no figure); default none written.
    progress : object, optional
        Has update(); one step per (amplitude, frequency); its set_postfix, if any, names
        the closed-loop limit cycle being solved.

    Returns
    -------
    xarray.Dataset
        The describing function over (amplitude, frequency) with the balance per
        amplitude; ``attrs["summary"]`` holds the balance and limit cycles as JSON.

    Examples
    --------
    >>> from pilotbdft.jobs.activations import Activations
    >>> df = rpc_describing(activations=Activations(a0=0.05),
    ...                     options=DescribingOptions(amplitudes=(1.0,), freqs=(2.0,)))
    >>> df["balance_gearing"].dims
    ('amplitude',)
    """
    from pilotbdft.analysis.loop.describing import describing_function
    from pilotbdft.analysis.steady.sweep import Setting, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.vehicle import Vehicle, load_vehicle
    s = setting or Setting()
    s = Setting(float(s.kp), float(s.kv), float(s.alpha))   # 1 and 1.0: one cache key
    opt, outputs = options or DescribingOptions(), Outputs.of(out)
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    pm = build_pilot_model(params)
    m, a0v, origin = _linear(pm, s, activations, veh, None if outputs is None else outputs.folder)
    freqs, gearings = opt.freqs, opt.gearings
    if freqs is None:
        if not np.isfinite(m.critical_frequency_hz) or m.critical_frequency_hz <= 0:
            raise ValueError("the linear loop has no oscillatory stability boundary: give freqs")
        freqs = np.linspace(0.75, 1.25, 9) * m.critical_frequency_hz
    if gearings is None:   # the nominal gearing, and either side of the linear boundary if any
        gearings = (1.0,) + ((1.1 * m.gain_margin, 1.3 * m.gain_margin) if np.isfinite(m.gain_margin) else ())
    df = describing_function(SweepRunner(pm), s, a0v, freqs, list(opt.amplitudes), progress=progress)
    summary = _balance(df, s, veh, m, gearings, opt.departure, origin)
    if opt.closed_loop:
        _closed_loop(pm, s, a0v, veh, summary, opt, progress)
        df.attrs["summary"] = json.dumps(json_ready(summary))
    if outputs is not None:
        _write(Path(outputs.folder), df, summary, outputs.plots)
    return df


def _balance(df, setting, veh, m, gearings, departure, origin):
    """The balance per amplitude and the limit cycles at `gearings` into `df`; returns
    the summary (also in ``df.attrs["summary"]``)."""
    from pilotbdft.analysis.loop.describing import harmonic_balance, limit_cycles
    kp, alpha, kv = setting.kp, setting.alpha, setting.kv
    bal = harmonic_balance(df, lambda f: veh.freqresp(f)[0])
    k = np.array([b[1] for b in bal])
    stick = [float(np.interp(b[0], df["frequency"].values, df["stick_amplitude"].values[i]))
             if np.isfinite(b[0]) else np.nan for i, b in enumerate(bal)]
    df["balance_gearing"] = ("amplitude", k, {"units": "1", "long_name": "gearing factor k_A of "
                                              "the first-harmonic balance (x nominal)"})
    df["balance_frequency"] = ("amplitude", np.array([b[0] for b in bal]), {"units": "Hz"})
    df["balance_stick_amplitude"] = ("amplitude", np.array(stick), {"units": "rad"})
    cycles = [{"gearing_factor": float(g), "gearing": float(g) * veh.gearing,
               "limit_cycles": limit_cycles(df, bal, float(g))} for g in gearings]
    summary = {"setting": {"kp": kp, "alpha": alpha, "kv": kv},
               "a0_origin": origin,
               "vehicle": veh.name, "gearing_unit": veh.gearing_unit, "nominal_gearing": veh.gearing,
               "linear": {"gain_margin": m.gain_margin, "critical_frequency_hz": m.critical_frequency_hz},
               "balance": [{"amplitude_mps2": float(a), "gearing_factor": float(kk), "frequency_hz": float(b[0]),
                            "stick_amplitude_rad": th} for a, kk, b, th in zip(df["amplitude"].values, k, bal, stick)],
               "departure": _departure(df["amplitude"].values, k, m.gain_margin, stick, departure),
               "gearings": cycles}
    df.attrs.update(vehicle=veh.name, linear_gain_margin=m.gain_margin,
                    linear_critical_frequency_hz=m.critical_frequency_hz, kp=kp, alpha=alpha, kv=kv,
                    channel="lateral specific force only")
    df.attrs["summary"] = json.dumps(json_ready(summary))
    return summary


def _closed_loop(pm, setting, a0v, veh, summary, opt, progress):
    """Each first-harmonic limit cycle solved again with the loop closed on every harmonic,
    checked on the coupled simulation; into `summary` (per gearing, "closed_loop")."""
    from dataclasses import asdict

    from pilotbdft.analysis.linear.pilot import linear_pilot
    from pilotbdft.analysis.loop import closed
    from pilotbdft.pilot.assembly import build_pilot_model
    eq = pm.equations()
    values = {"alpha": setting.alpha, "kp": setting.kp, "kv": setting.kv}
    if a0v is not None:
        values["a0"] = a0v
    lp = linear_pilot(pm, eq.param_vector(values))
    cl = closed.ClosedLoop(pm, lp, lambda f: veh.freqresp(f)[0])
    i = cl.stick_index
    build = lambda: build_pilot_model(pm.params, pm.options)
    for b in summary["balance"]:   # the margin at each amplitude, the loop closed on every harmonic
        if not (np.isfinite(b["gearing_factor"]) and np.isfinite(b["frequency_hz"])):
            b["closed_loop"] = None
            continue
        if progress is not None and hasattr(progress, "set_postfix"):
            progress.set_postfix(closed_loop=f"A {b['amplitude_mps2']:g} m/s^2")
        at = cl.balance_at(b["gearing_factor"], b["amplitude_mps2"], b["frequency_hz"])
        b["closed_loop"] = {"gearing_factor": at.gain, "frequency_hz": at.frequency_hz,
                            "stick_amplitude_rad": at.stick_amplitude_rad, "converged": at.converged}
    for g in summary["gearings"]:
        g["closed_loop"] = []
        for c in g["limit_cycles"]:
            if progress is not None and hasattr(progress, "set_postfix"):
                progress.set_postfix(closed_loop=f"gearing x{g['gearing_factor']:.3g}")
            lc = cl.limit_cycle(g["gearing_factor"], c["amplitude_mps2"], c["frequency_hz"])
            _, sol = cl.response(lc.gain, lc.amplitude_mps2, lc.frequency_hz)
            row = {**asdict(lc), "first_harmonic_only_amplitude_mps2": c["amplitude_mps2"],
                   "coupled_check": closed.check_on_coupled(build, veh.sys, lc, sol, lp, i,
                                                            opt.coupled_periods)}
            if opt.from_rest_s > 0:
                row["from_rest"] = closed.from_rest(build, veh.sys, lc.gain, lp, i,
                                                    lc.frequency_hz, opt.from_rest_s)
            g["closed_loop"].append(row)


def _units(gearing_unit):
    """The units map of limit_cycles.json: the unit of every number whose key names none
    (io.units.key_unit). The setting, the gearing factors (x nominal, also the closed
    loop's "gain"), margins, period counts and relative changes are pure numbers; gearings
    are in the vehicle's gearing unit."""
    from pilotbdft.jobs.rpc import margin_units
    gearing = margin_units(gearing_unit)["nominal_gearing"]
    return {**dict.fromkeys(("kp", "alpha", "kv", "gearing_factor", "gain", "gain_margin",
                             "periods", "relative_change", "relative_spread"), "1"),
            "gearing": gearing, "nominal_gearing": gearing}


def _write(out, df, summary, plots):
    from pilotbdft.io.files import write_json
    from pilotbdft.io.writers import write
    out.mkdir(parents=True, exist_ok=True)
    write(df, out / "describing.nc")
    write_json(out / "limit_cycles.json", {**summary, "units": _units(summary["gearing_unit"])})
    # strict; history, inputs hash (io.provenance)
    if plots:
        from pilotbdft.plotting.describing import balance_gearing
        balance_gearing(df, out / "describing.png")
