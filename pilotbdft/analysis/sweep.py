"""BDFT of a setting (kp, kv, alpha, amplitude, model): activations, equilibrium, sweep.

Results are written as frequencies complete (`bdft.csv` rows and `spectra.csv` rows), so a
sweep interrupted part way keeps what it did, and rerunning continues where it stopped.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .bdft import equilibrium, fit_harmonic, spectrum, steady_states
from .compiled import cycle_integrator

BDFT_COLUMNS = ["setting", "model", "kp", "kv", "alpha", "amplitude_mps2", "frequency_hz",
                "gain_rad_per_mps2", "phase_deg", "residual_rms_rad", "outside_power_share",
                "cycles_used", "converged"]


@dataclass(frozen=True)
class Setting:
    kp: float = 0.5
    kv: float = 0.0
    alpha: float = 1.0
    amplitude: float = 1.0
    pilot: bool = True

    @property
    def label(self) -> str:
        if not self.pilot:
            return "bare stick"
        return f"kp={self.kp:g}, alpha={self.alpha:g}" + (f", kv={self.kv:g}" if self.kv else "")

    def check(self):
        for name in ("kp", "kv", "alpha", "amplitude"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
        if self.amplitude <= 0:
            raise ValueError(f"amplitude must be > 0 m/s^2, got {self.amplitude}")
        if self.alpha <= 0:
            raise ValueError(f"alpha must be > 0, got {self.alpha}")


def _read_done(path: Path, label: str) -> dict:
    done = {}
    if path.exists():
        with path.open() as fh:
            for row in csv.DictReader(fh):
                if row.get("setting") == label:
                    done[round(float(row["frequency_hz"]), 9)] = row
    return done


def _append(path: Path, columns, rows):
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        if new:
            w.writeheader()
        w.writerows(rows)


class SweepRunner:
    """Holds one compiled cycle integrator per model and runs settings through it."""

    def __init__(self, pm, points_per_cycle=64, cycles=4, tol=1e-3, max_cycles=400,
                 rtol=1e-6, atol=1e-8):
        # tolerances act on the response scaled by the amplitude (see cycle_integrator):
        # 1e-6 changes the gains by ~1e-6 relative against 1e-7, at half the cost
        self.pm, self.eq = pm, pm.equations()
        self.ci = cycle_integrator(self.eq, cycles=cycles, points_per_cycle=points_per_cycle,
                                   rtol=rtol, atol=atol)
        self.tol, self.max_cycles = tol, max_cycles
        self.stick_index = self.eq.state_slices[pm.stick_state].start

    def param_vector(self, setting: Setting, a0=None):
        values = {"alpha": setting.alpha}
        if self.pm.muscles:
            values.update(kp=setting.kp, kv=setting.kv, a0=np.asarray(a0, float))
        return self.eq.param_vector(values)

    def run(self, setting: Setting, freqs, a0=None, out_dir=None, progress=None,
            model_name="default"):
        setting.check()
        pv = self.param_vector(setting, a0)
        x_start, rate = equilibrium(self.eq, pv, self.eq.state_vector(self.pm.initial_state(0.0)))
        label = setting.label
        out_dir = Path(out_dir) if out_dir else None
        done = _read_done(out_dir / "bdft.csv", label) if out_dir else {}
        todo = [f for f in freqs if round(float(f), 9) not in done]
        if progress is not None and len(todo) < len(freqs):
            progress.update(len(freqs) - len(todo))

        def record(ss):
            h = fit_harmonic(ss.tau, ss.theta, setting.amplitude)
            row = {"setting": label, "model": model_name, "kp": setting.kp, "kv": setting.kv,
                   "alpha": setting.alpha, "amplitude_mps2": setting.amplitude,
                   "frequency_hz": ss.freq, "gain_rad_per_mps2": h.gain, "phase_deg": h.phase_deg,
                   "residual_rms_rad": h.residual_rms, "outside_power_share": h.outside_share,
                   "cycles_used": ss.cycles_used, "converged": ss.converged}
            orders, amp = spectrum(ss.theta, self.ci.cycles)
            spec = [{"setting": label, "frequency_hz": ss.freq, "order": o,
                     "response_hz": o * ss.freq, "amplitude_rad": a}
                    for o, a in zip(orders, amp)]
            if out_dir:
                _append(out_dir / "bdft.csv", BDFT_COLUMNS, [row])
                _append(out_dir / "spectra.csv", list(spec[0]), spec)
            done[round(ss.freq, 9)] = row
            spectra[round(ss.freq, 9)] = amp

        spectra = {}
        if out_dir:
            out_dir.mkdir(parents=True, exist_ok=True)
            for r in _read_spectra(out_dir / "spectra.csv", label):
                spectra[r[0]] = r[1]
        if todo:
            steady_states(self.ci, x_start, pv, todo, setting.amplitude, self.stick_index,
                          self.tol, self.max_cycles, on_done=record, progress=progress)
        return to_dataset(setting, freqs, done, spectra, self.ci.cycles, rate)


def _read_spectra(path: Path, label: str):
    if not path.exists():
        return []
    acc = {}
    with path.open() as fh:
        for row in csv.DictReader(fh):
            if row["setting"] == label:
                acc.setdefault(round(float(row["frequency_hz"]), 9), []).append(float(row["amplitude_rad"]))
    return [(k, np.array(v)) for k, v in acc.items()]


def to_dataset(setting, freqs, rows, spectra, cycles, eq_rate=np.nan) -> xr.Dataset:
    freqs = np.sort(np.asarray(freqs, float))
    keys = [round(float(f), 9) for f in freqs]
    get = lambda col, typ=float: np.array([typ(rows[k][col]) if k in rows else np.nan for k in keys])
    conv = np.array([str(rows[k]["converged"]) in ("True", "1", "true") if k in rows else False
                     for k in keys])
    n_ord = max((len(v) for v in spectra.values()), default=1)
    spec = np.full((len(keys), n_ord), np.nan)
    for i, k in enumerate(keys):
        if k in spectra:
            spec[i, :len(spectra[k])] = spectra[k]
    ds = xr.Dataset(
        {"gain": ("frequency", get("gain_rad_per_mps2"), {"units": "rad/(m/s^2)"}),
         "phase": ("frequency", get("phase_deg"), {"units": "deg"}),
         "residual_rms": ("frequency", get("residual_rms_rad"), {"units": "rad"}),
         "outside_power_share": ("frequency", get("outside_power_share"), {"units": "1"}),
         "cycles_used": ("frequency", get("cycles_used")),
         "converged": ("frequency", conv),
         "spectrum": (("frequency", "order"), spec, {"units": "rad"})},
        coords={"frequency": ("frequency", freqs, {"units": "Hz"}),
                "order": ("order", np.arange(n_ord) / cycles,
                          {"units": "1", "long_name": "response / excitation frequency"})})
    ds.attrs.update(setting=setting.label, kp=setting.kp, kv=setting.kv, alpha=setting.alpha,
                    amplitude_mps2=setting.amplitude, pilot=int(setting.pilot),
                    equilibrium_max_rate=float(eq_rate))
    return ds


def trend_numbers(ds: xr.Dataset) -> dict:
    """Resonant frequency and peak gain, and mean gain below 1 Hz."""
    g = ds["gain"].values
    f = ds["frequency"].values
    ok = np.isfinite(g)
    if not ok.any():
        return {"resonance_hz": np.nan, "peak_gain": np.nan, "low_freq_gain": np.nan}
    i = int(np.nanargmax(g))
    low = g[(f < 1.0) & ok]
    return {"resonance_hz": float(f[i]), "peak_gain": float(g[i]),
            "low_freq_gain": float(np.mean(low)) if low.size else float("nan")}


def save_json(path, obj):
    Path(path).write_text(json.dumps(obj, indent=2, default=float))
