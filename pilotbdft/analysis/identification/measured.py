"""Task studies over (kp, alpha) and comparison with measured BDFT. Identification of the
setting that best matches a measurement (the chapter's "iterative procedure", automated)
is in `analysis.identification.fit`."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

__all__ = ["MEASURED_COLUMNS", "MeasuredDataError", "Measured", "read_measured", "misfit",
           "comparison_table"]

MEASURED_COLUMNS = ("frequency_hz", "gain_rad_per_mps2", "phase_deg")


class MeasuredDataError(ValueError):
    """A measured-BDFT file that cannot be read (names the file and the problem)."""


@dataclass
class Measured:
    """Measured BDFT points: frequency [Hz], gain [rad/(m/s^2)], phase [deg], task label."""
    frequency_hz: np.ndarray
    gain: np.ndarray
    phase_deg: np.ndarray
    task: np.ndarray

    def tasks(self):
        return sorted(set(self.task))

    def select(self, task):
        k = self.task == task
        return Measured(self.frequency_hz[k], self.gain[k], self.phase_deg[k], self.task[k])


def read_measured(path) -> Measured:
    """CSV with columns frequency_hz, gain_rad_per_mps2, phase_deg and optionally task."""
    path = Path(path)
    if not path.exists():
        raise MeasuredDataError(f"{path}: no such file")
    if path.is_dir():
        raise MeasuredDataError(f"{path}: is a folder, expected a CSV file")
    try:
        path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise MeasuredDataError(f"{path}: not a UTF-8 text file") from None
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        missing = [c for c in MEASURED_COLUMNS if c not in cols]
        if missing:
            raise MeasuredDataError(f"{path}: missing column(s) {', '.join(missing)} "
                                    f"(has {', '.join(cols) or 'none'})")
        f, g, ph, task = [], [], [], []
        for i, row in enumerate(reader, start=2):
            try:
                vals = [float(row[c]) for c in MEASURED_COLUMNS]
            except (TypeError, ValueError):
                raise MeasuredDataError(f"{path}: line {i}: non-numeric value in "
                                        f"{', '.join(MEASURED_COLUMNS)}") from None
            if not all(np.isfinite(vals)) or vals[0] <= 0 or vals[1] <= 0:
                raise MeasuredDataError(f"{path}: line {i}: need finite values, frequency > 0 "
                                        "and gain > 0 (the misfit compares log gains)")
            f.append(vals[0]), g.append(vals[1]), ph.append(vals[2])
            task.append(row.get("task") or "measured")
    if not f:
        raise MeasuredDataError(f"{path}: no data rows")
    return Measured(np.array(f), np.array(g), np.array(ph), np.array(task))


def misfit(ds: xr.Dataset, meas: Measured, phase_weight=0.0) -> float:
    """RMS of log10 gain error (decades), plus optional phase error (in units of 90 deg)."""
    g = np.interp(np.log(meas.frequency_hz), np.log(ds["frequency"].values), ds["gain"].values)
    e = np.log10(np.maximum(g, 1e-300)) - np.log10(np.maximum(meas.gain, 1e-300))
    err = np.mean(e ** 2)
    if phase_weight:
        ph = np.interp(np.log(meas.frequency_hz), np.log(ds["frequency"].values), ds["phase"].values)
        d = (ph - meas.phase_deg + 180) % 360 - 180
        err += phase_weight * np.mean((d / 90.0) ** 2)
    return float(np.sqrt(err))


def comparison_table(ds, meas: Measured):
    """Model against measured BDFT at every measured frequency (model interpolated in
    log-frequency): one dict per row with both gains and phases and their differences."""
    g = np.interp(np.log(meas.frequency_hz), np.log(ds["frequency"].values), ds["gain"].values)
    ph = np.interp(np.log(meas.frequency_hz), np.log(ds["frequency"].values), ds["phase"].values)
    return [{"frequency_hz": f, "measured_gain": gm, "model_gain": gg,
             "gain_error_pct": 100 * (gg / gm - 1) if gm else np.nan,
             "measured_phase_deg": pm, "model_phase_deg": pp,
             "phase_error_deg": (pp - pm + 180) % 360 - 180}
            for f, gm, gg, pm, pp in zip(meas.frequency_hz, meas.gain, g, meas.phase_deg, ph)]
