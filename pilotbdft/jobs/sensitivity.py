"""Which data-file numbers drive the BDFT: ranked elasticities and a tornado chart.

The pilot model is built with every data-file quantity symbolic, linearised at its static
equilibrium for one setting (kp, alpha, a0), and differentiated exactly
(`analysis.sensitivity`). Each data-file entry is scaled as a whole (a mass, a 3-vector
of a point, a stiffness triple) and its elasticity d ln(result) / d ln(scale) reported
for the resonance frequency, the peak gain and the gain at every frequency; phase
sensitivities are d phase / d ln(scale) in degrees. Activations a0 are held fixed (a
given value, 0.05 for every muscle by default, or the optimiser's a0 for the nominal
pilot): their own dependence on the data (through the optimiser) is not included.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.analysis.operating import reflex_params
from pilotbdft.analysis.sensitivity import datafile_chain, response_sensitivity
from pilotbdft.io.netcdf import write_csv
from pilotbdft.io.writers import write
from pilotbdft.pilot.assembly import build_pilot_model
from pilotbdft.pilot.params import load_pilot
from pilotbdft.jobs.activations import FIXED_A0

__all__ = ["run_sensitivity"]


def _activations(params, activations, setting, out):
    """(a0, its origin): fixed, or the optimiser's for the nominal pilot (through the
    result store, as bdft)."""
    from pilotbdft.jobs.activations import parse_a0
    fixed = parse_a0(activations.a0, [mu.label for mu in params.enabled_muscles])
    if fixed is not None:
        return fixed, f"fixed {np.unique(fixed).round(4).tolist()}"
    res = activations.resolve(build_pilot_model(params), out, setting)[1]
    return np.asarray(res.a0, float), "optimised (nominal pilot)"


def _setting_columns(eq, pvec, kp, alpha):
    """Setting parameters as extra 'entries': d p / d ln kp, d p / d ln alpha."""
    cols, names = [], []
    for name, val in (("kp", kp), ("alpha", alpha)):
        col = np.zeros(eq.p.numel())
        col[eq.param_slices[name]] = val
        cols.append(col), names.append(f"setting.{name}")
    return names, np.column_stack(cols)


@recorded("run_sensitivity")
def run_sensitivity(out, params=None, setting=None, *, activations=FIXED_A0, freqs=None,
                    top=15, progress=None) -> xr.Dataset:
    """Elasticities of resonance, peak gain, gain and phase to every data-file entry.

    Writes `sensitivity.csv` (ranked by the larger of |e_resonance| and |e_peak_gain|),
    `sensitivity_by_frequency.csv`, `sensitivity.nc` and `tornado.png` in `out`.

    Parameters
    ----------
    out : str or Path
        The output folder.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    setting : Setting, optional
        kp, kv and alpha (default ``Setting()``: kp 0.5, kv 0, alpha 1).
    activations : Activations
        a0, held fixed while differentiating: DEFAULT_A0 for every muscle by default, a
        value or one per muscle, or with ``a0=None`` the optimiser's for the nominal
        pilot (kept in the result store of `activations.cache`, else of `out`).
    freqs : array_like, optional
        Frequencies, Hz (default 20 log-spaced over 0.8-8 Hz).
    top : int
        Entries in the tornado chart.
    progress : callable, optional
        Called once per data-file entry differentiated.

    Returns
    -------
    xarray.Dataset
        e_resonance, e_peak_gain over parameter, e_gain and d_phase over (parameter,
        frequency), the linearised gain and phase.

    Examples
    --------
    >>> import tempfile
    >>> ds = run_sensitivity(tempfile.mkdtemp(), freqs=[1.0, 2.0], top=5)
    >>> ds["e_resonance"].dims
    ('parameter',)
    """
    from pilotbdft.analysis.steady.sweep import Setting
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = params if params is not None else load_pilot()
    s = setting or Setting()
    kp, kv, alpha = s.kp, s.kv, s.alpha
    freqs = np.geomspace(0.8, 8.0, 20) if freqs is None else np.asarray(freqs, float)
    a0v, a0_origin = _activations(params, activations, s, out)
    pm = build_pilot_model(params, symbolic="all")
    eq = pm.equations()
    # l_op at the nominal operating point (the default reading); it is held there while
    # differentiating, so the reflex stiffness enters the equilibrium's parameter derivative
    pvec = reflex_params(pm, eq.param_vector({"kp": kp, "kv": kv, "alpha": alpha, "a0": a0v}))
    res = response_sensitivity(pm, pvec, freqs)
    paths, T, failed = datafile_chain(params, eq, progress=progress)
    extra, Ts = _setting_columns(eq, pvec, kp, alpha)
    paths, T = paths + extra, np.column_stack([T, Ts])
    ds = xr.Dataset(
        {"e_resonance": ("parameter", res.d_log_resonance @ T, {"units": "1"}),
         "e_peak_gain": ("parameter", res.d_log_peak @ T, {"units": "1"}),
         "e_gain": (("parameter", "frequency"), (res.d_log_gain @ T).T, {"units": "1"}),
         "d_phase": (("parameter", "frequency"), (res.d_phase_deg @ T).T, {"units": "deg"}),
         "gain": ("frequency", res.gain, {"units": "rad/(m/s^2)"}),
         "phase": ("frequency", res.phase_deg, {"units": "deg"})},
        coords={"parameter": ("parameter", paths, {"units": "1"}),
                "frequency": ("frequency", freqs, {"units": "Hz"})})
    ds.attrs.update(kp=kp, kv=kv, alpha=alpha, a0_origin=a0_origin, resonance_hz=res.resonance_hz,
                    peak_gain=res.peak_gain, equilibrium_max_rate=res.equilibrium_residual,
                    failed_entries=", ".join(failed) or "none",
                    method="exact AD of the linearised model at the static equilibrium "
                           "(implicit function theorem); loader chained by central differences")
    _write(ds, params, out, top)
    return ds


def _source_kind(params, path):
    src = params.source_of.get(path, "")
    if path.startswith("setting."):
        return "setting"
    return "assumption" if src.lower().startswith("assumption") else "sourced"


def _write(ds, params, out, top):
    from pilotbdft.plotting import tornado
    from matplotlib.figure import Figure
    rank = np.maximum(np.abs(ds["e_resonance"].values), np.abs(ds["e_peak_gain"].values))
    order = np.argsort(-np.nan_to_num(rank, nan=-1))
    table = pd.DataFrame({
        "rank": np.arange(1, order.size + 1), "parameter": ds["parameter"].values[order],
        "source": [_source_kind(params, p) for p in ds["parameter"].values[order]],
        "e_resonance": ds["e_resonance"].values[order], "e_peak_gain": ds["e_peak_gain"].values[order],
        "e_gain_rms": np.sqrt(np.mean(ds["e_gain"].values ** 2, axis=1))[order],
        "d_phase_rms": np.sqrt(np.mean(ds["d_phase"].values ** 2, axis=1))[order]})
    write_csv(table, out / "sensitivity.csv", units={
        "rank": "1", "e_resonance": "1", "e_peak_gain": "1", "e_gain_rms": "1", "d_phase_rms": "deg"})
    long = ds[["e_gain", "d_phase"]].to_dataframe().reset_index()
    write_csv(long, out / "sensitivity_by_frequency.csv",
              units={"frequency": "Hz", "e_gain": "1", "d_phase": "deg"})
    write(ds, out / "sensitivity.nc")
    fig = Figure(figsize=(13, 0.32 * top + 1.8), layout="constrained")
    axes = fig.subplots(1, 2)
    labels = list(ds["parameter"].values)
    tornado(labels, ds["e_resonance"].values, ax=axes[0], top=top,
            title=f"resonance frequency ({ds.attrs['resonance_hz']:.2f} Hz)")
    tornado(labels, ds["e_peak_gain"].values, ax=axes[1], top=top,
            title=f"peak gain ({ds.attrs['peak_gain']:.4f} rad/(m/s²))")
    fig.suptitle(f"BDFT elasticities to data-file entries (linearised; kp={ds.attrs['kp']:g}, "
                 f"α={ds.attrs['alpha']:g}, a0 {ds.attrs['a0_origin']})", fontsize=11)
    from pilotbdft.io.files import atomic_path
    with atomic_path(out / "tornado.png") as tmp:
        fig.savefig(tmp, dpi=120)
