"""Job: amplitude dependence of the pilot-vehicle loop. The pilot's describing function from
nonlinear sweeps at several lateral amplitudes, the first-harmonic balance of the closed
loop per amplitude, and the predicted limit cycles at chosen gearings (`analysis.describing`;
lateral channel only). Writes describing.nc, limit_cycles.json and describing.png."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..io.files import json_ready

__all__ = ["rpc_describing", "AMPLITUDES"]

AMPLITUDES = (0.05, 0.3, 1.0, 2.0, 4.0, 8.0)   # m/s^2, lateral specific force
PILOT_INPUTS = ["accel_lateral", "accel_vertical"]


def _linear(pm, kp, alpha, kv, a0, veh, cache):
    """(linear margins, a0, its origin) of the setting."""
    from ..analysis.rpc import loop_transfer, margins
    from .linearize import pilot_statespace
    P, a0v, origin = pilot_statespace(pm, kp, alpha, kv, a0, cache, reduce_to="minimal",
                                      inputs=PILOT_INPUTS, outputs=["stick_angle"])
    return margins(loop_transfer(P, veh.sys)), a0v, origin


def _departure(amplitudes, k, k_lin, stick, rel):
    """First amplitude whose balance gearing differs from the linear one by more than `rel`
    (relative): the amplitude from which the linear margin no longer holds to that rule."""
    for a, ka, th in zip(amplitudes, k, stick):
        if np.isfinite(ka) and abs(ka - k_lin) > rel * k_lin:
            return {"amplitude_mps2": float(a), "stick_amplitude_rad": float(th),
                    "gearing_factor": float(ka), "rule": f"|k_A - k_linear| > {rel:g} k_linear"}
    return None


def rpc_describing(params=None, *, vehicle=None, kp=0.5, alpha=1.0, kv=0.0, a0=None,
                   amplitudes=AMPLITUDES, freqs=None, gearings=None, departure=0.01, out=None,
                   store_dir=None, progress=None, plots=True) -> xr.Dataset:
    """Describing function N(A, f) of the pilot at (kp, alpha, kv) (a0 as in
    `jobs.activations`; optimised and cached by default), the balance gearing factor k_A
    and frequency per amplitude, and the limit cycles at each gearing factor of `gearings`
    (x nominal; default: 1, 1.1 and 1.3 x the linear gain margin). `freqs` (Hz, default 9
    points over 0.75-1.25 x the linear critical frequency) must bracket the balance.
    `progress`: an object with update(), one step per (amplitude, frequency)."""
    from ..analysis.describing import describing_function, harmonic_balance, limit_cycles
    from ..analysis.sweep import Setting, SweepRunner
    from ..pilot.assembly import build_pilot_model
    from ..vehicle import Vehicle, load_vehicle
    kp, alpha, kv = float(kp), float(alpha), float(kv)   # 1 and 1.0: one cache key
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    pm = build_pilot_model(params)
    m, a0v, origin = _linear(pm, kp, alpha, kv, a0, veh, store_dir or out)
    if freqs is None:
        if not np.isfinite(m.critical_frequency_hz) or m.critical_frequency_hz <= 0:
            raise ValueError("the linear loop has no oscillatory stability boundary: give freqs")
        freqs = np.linspace(0.75, 1.25, 9) * m.critical_frequency_hz
    if gearings is None:   # the nominal gearing, and either side of the linear boundary if any
        gearings = (1.0,) + ((1.1 * m.gain_margin, 1.3 * m.gain_margin) if np.isfinite(m.gain_margin) else ())
    df = describing_function(SweepRunner(pm), Setting(kp, kv, alpha), a0v, freqs, amplitudes,
                             progress=progress)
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
    if out is not None:
        _write(Path(out), df, summary, plots)
    return df


def _write(out, df, summary, plots):
    from ..io.files import atomic_text
    from ..io.writers import write
    out.mkdir(parents=True, exist_ok=True)
    write(df, out / "describing.nc")
    atomic_text(out / "limit_cycles.json", json.dumps(json_ready(summary), indent=2, allow_nan=False))
    if plots:
        from ..plotting.describing import balance_gearing
        balance_gearing(df, out / "describing.png")
