"""The BDFT job: for every setting, activations, equilibrium and the frequency sweep,
each finished unit committed to the output folder's result store; then the exports
(bdft.csv, spectra.csv, bdft.nc, summary.json, bdft.png, spectrogram.png), each written to a
temporary name and renamed.

A unit (the equilibrium of a setting, or one frequency of one setting: fit row and spectrum
together) is keyed by a hash of everything that determines it: the model (data file bytes,
resolved values, build options), the setting (kp, kv, alpha, amplitude, pilot), a0, the
frequency, the sweep options (tolerances, cycles, grid) and the hash of the source that
computes it (`pilotbdft._code`). A rerun with the same inputs and code reuses every unit; any change recomputes exactly the units it touches.
"""
from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.analysis import interrupt, native
from pilotbdft._code import source_hash
from pilotbdft.analysis.steady.sweep import (BDFT_COLUMNS, SweepIO, SweepOptions,
                              SweepRunner, freq_key,
                              sweep_memory_bytes, trend_numbers, unique_freqs)
from pilotbdft.io.store import file_digest, inputs_hash
from pilotbdft.io.writers import write
from pilotbdft.io.files import atomic_path, write_json
from pilotbdft.jobs._base import (BARE_STICK, PILOT_SETTINGS, Outputs, check_memory,
                                  model_identity, no_progress, open_store)
from pilotbdft.jobs.activations import Activations, pending, prefetch

__all__ = ["run_bdft", "sweep_setting", "check_sweep_memory", "export_tables", "export_netcdf",
           "DEFAULT_SETTINGS", "PILOT_SETTINGS", "BARE_STICK", "prefetch", "prepare_sweeps",
           "open_sweeps", "OpenSweeps", "pilot_setting", "export_all", "EXPORTS"]

DEFAULT_SETTINGS = PILOT_SETTINGS + (BARE_STICK,)


def _unit_key(ident, setting, a0, runner, freq=None, kind="bdft"):
    return inputs_hash(kind=kind, model=ident, setting=dataclasses.asdict(setting),
                       a0=None if a0 is None else np.asarray(a0, float),
                       sweep=runner.options if kind == "bdft" else None,
                       freq=freq, code=source_hash(__name__))


def sweep_setting(runner, store, setting, freqs, a0=None, progress=no_progress,
                  model_name="default"):
    """One setting's BDFT through the store: stored units are reused, new ones committed
    one by one as they finish (a crash loses at most the units in progress)."""
    ident = model_identity(runner.pm)
    freqs = unique_freqs(freqs)
    keys = {f: _unit_key(ident, setting, a0, runner, f) for f in freqs}
    done = {}
    for f, k in keys.items():
        hit = store.get(k)
        if hit is not None:
            row = {**hit.record, "setting": setting.label, "model": model_name}
            carry = ((float(hit.arrays["carry_hz"][0]), hit.arrays["carry_states"],
                      int(hit.arrays["carry_oversample"][0]))
                     if "carry_states" in hit.arrays else None)
            done[f] = (row, hit.arrays["spectrum"], carry)
    start = None
    if len(done) < len(freqs):
        ekey = _unit_key(ident, setting, a0, runner, kind="equilibrium")
        hit = store.get(ekey)
        if hit is None:
            with progress(4, f"equilibrium {setting.label}", "round") as bar:
                rounds = []

                def between_rounds():   # called before each settling round
                    interrupt.check()
                    bar.update(1 if rounds else 0)
                    rounds.append(1)
                x, rate = runner.equilibrium(setting, a0, check=between_rounds)
            store.put(ekey, {"max_rate": rate}, {"x": x}, kind="equilibrium")
        else:
            x, rate = hit.arrays["x"], hit.record["max_rate"]
        start = (x, rate)
    else:
        hit = store.get(_unit_key(ident, setting, a0, runner, kind="equilibrium"))
        start = (None, hit.record["max_rate"]) if hit is not None else None

    def commit(row, amp, carry=None):   # with the continuation's carry: a resume repeats it
        arrays = {"spectrum": amp}
        if carry is not None:
            arrays.update(carry_hz=np.array([carry[0]]), carry_states=np.asarray(carry[1]),
                          carry_oversample=np.array([carry[2]]))
        store.put(keys[freq_key(row["frequency_hz"])], row, arrays, kind="bdft")

    with progress(len(freqs), setting.label, "freq") as bar:
        return runner.run(setting, freqs, a0, SweepIO(done, commit, bar, interrupt.check),
                          model_name, start=start)


def check_sweep_memory(nx, n_settings, n_freqs, batch=8, points_per_cycle=64, cycles=4):
    """Refuse a sweep whose estimated memory is beyond the budget (before any work): one
    setting's sweep in flight, plus every setting's results held three times (datasets,
    their combination, the netCDF encoding)."""
    held = n_settings * n_freqs * (points_per_cycle * cycles // 2 + 9) * 8 * 3
    check_memory(sweep_memory_bytes(nx, n_freqs, batch, points_per_cycle, cycles) + held,
                 f"{n_settings} setting(s) x {n_freqs} frequencies",
                 "ask for fewer frequencies or split the band over several runs")


def _number(v):
    """A CSV cell: the value, or empty for NaN (not computed: a marched frequency)."""
    v = float(v)
    return "" if not np.isfinite(v) else (str(int(v)) if v.is_integer() and abs(v) < 1e9 else repr(v))


def export_tables(results, folder):
    """bdft.csv (one row per setting and frequency) and spectra.csv (one row per setting,
    frequency and harmonic order), streamed row by row, each renamed into place."""
    with atomic_path(folder / "bdft.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(BDFT_COLUMNS)
        for ds in results:
            a = ds.attrs
            for i, f in enumerate(ds["frequency"].values):
                if not np.isfinite(ds["gain"].values[i]):
                    continue
                w.writerow([a["setting"], a.get("model", ""), a["kp"], a["kv"], a["alpha"],
                            a["amplitude_mps2"], repr(float(f))] +
                           [repr(float(ds[v].values[i])) for v in
                            ("gain", "phase", "residual_rms", "outside_power_share")] +
                           [int(ds["cycles_used"].values[i]), bool(ds["converged"].values[i])] +
                           [_number(ds[v].values[i]) if v in ds else ""
                            for v in ("hb_residual", "harmonics", "floquet_max",
                                      "hb_pin_exact", "hb_oversample")])
    with atomic_path(folder / "spectra.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["setting", "frequency_hz", "order", "response_hz", "amplitude_rad"])
        for ds in results:
            orders = ds["order"].values
            for i, f in enumerate(ds["frequency"].values):
                for o, amp in zip(orders, ds["spectrum"].values[i]):
                    if np.isfinite(amp):
                        w.writerow([ds.attrs["setting"], repr(float(f)), repr(float(o)),
                                    repr(float(o * f)), repr(float(amp))])


def export_netcdf(results, path, attrs=None):
    """The datasets combined over `setting` as CF netCDF (io.netcdf), renamed into place."""
    from pilotbdft.io.netcdf import combine_settings, write_netcdf
    combined = combine_settings(results)
    write_netcdf(combined, path, attrs)
    return combined


def _plot(fn, path, *args, **kw):
    """Draw the figure `fn` (a plotting function, or its name in `pilotbdft.plotting`,
    imported here with matplotlib) to `path`, renamed into place."""
    if isinstance(fn, str):
        import pilotbdft.plotting
        fn = getattr(pilotbdft.plotting, fn)
    with atomic_path(path) as tmp:
        fn(*args, tmp, **kw)


def pilot_setting(sweeps, setting, activations, progress=no_progress, model_name="default"):
    """One pilot setting through `sweeps` (`OpenSweeps`): its activations (`Activations`:
    given, or optimised and cached in `sweeps.a0_store`), its sweep through the store, a0
    and its origin recorded. Returns (ds, a0, OptimResult or None)."""
    from pilotbdft.io.netcdf import with_activations
    pm = sweeps.runner.pm
    a, opt = activations.resolve(pm, sweeps.a0_store, setting, progress) if pm.muscles else (None, None)
    ds = sweep_setting(sweeps.runner, sweeps.store, setting, sweeps.freqs, a, progress, model_name)
    ds.attrs.update(model=model_name,
                    a0_origin="optimised" if opt else "given" if a is not None else "none (no muscles)")
    if a is not None:
        ds = with_activations(ds, a, pm.params.enabled_muscles)
    return ds, a, opt


@dataclass(frozen=True)
class OpenSweeps:
    """What a sweep job works with: the frequencies without repeats, the runner, the result
    store of the output folder and the one that keeps optimised a0."""
    freqs: np.ndarray
    runner: SweepRunner
    store: object
    a0_store: object


def open_sweeps(pm, out, activations, n_sweeps, freqs, sweep=None) -> OpenSweeps:
    """The memory check of `n_sweeps` settings, then the frequencies, a runner with the
    `SweepOptions` `sweep`, the result store in `out` and the one of `activations`."""
    sweep = sweep or SweepOptions()
    check_sweep_memory(pm.equations().nx, n_sweeps, np.unique(freqs).size, sweep.batch,
                       sweep.points_per_cycle, sweep.cycles)
    store = open_store(out)
    return OpenSweeps(unique_freqs(freqs), SweepRunner(pm, sweep), store, activations.store(store))


def _gains(settings):
    return [(s.kp, s.kv, s.alpha) for s in settings if s.pilot]


def prepare_sweeps(pm, out, activations, settings, freqs, sweep=None, progress=no_progress):
    """The common start of a sweep job: `open_sweeps`, and the activations of every pilot
    setting optimised up front (in parallel). Returns the `OpenSweeps`."""
    sweeps = open_sweeps(pm, out, activations, len(settings), freqs, sweep)
    prefetch(pm, sweeps.a0_store, activations.a0, _gains(settings), activations.method, progress)
    return sweeps


def _bare(setting):
    """A bare-stick setting as its units are keyed: only the amplitude counts."""
    return dataclasses.replace(setting, kp=0.0, kv=0.0, alpha=1.0)


def _compiled_beside(runner):
    """The sweep's functions, which a first run compiles beside the optimiser's adjoint
    library (imported here: a rerun from the store needs neither, nor scipy.linalg)."""
    from pilotbdft.analysis.steady.space import native_functions
    return native_functions(runner.eq)


@recorded("run_bdft")
def run_bdft(out, freqs, settings=DEFAULT_SETTINGS, *, params=None, model=None, sweep=None,
             activations=None, progress=no_progress) -> xr.Dataset:
    """BDFT of every setting, resumable through the result store of the output folder.

    Each finished unit (a setting's equilibrium, or one frequency of one setting) is
    committed as it finishes, so a rerun with the same inputs reuses every unit; then the
    exports `EXPORTS` are written (each to a temporary name, renamed).

    Parameters
    ----------
    out : str, Path or Outputs
        The output folder, or `Outputs` (folder, further `exports`, `plots`, the
        `model_name` written into the results, default "default").
    freqs : array_like
        Excitation frequencies, Hz (`analysis.steady.marching.parse_freqs` reads "0.8:8:20").
    settings : sequence of Setting
        The settings (kp, kv, alpha, amplitude); one with ``pilot=False`` is the bare
        stick (only its amplitude counts). Default: the chapter's two settings
        (`PILOT_SETTINGS`) and the bare stick.
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    model : ModelOptions, optional
        How the pilot is built (reflex reading, muscles, muscle law; default
        `ModelOptions()`). The bare stick is built with the default options.
    sweep : SweepOptions, optional
        Solver ("periodic": harmonic balance, or "marching"), tolerance, cycles, axis.
    activations : Activations, optional
        a0 of each setting: None optimises by eq. (59) (kept in the result store of
        `activations.cache` or of the output folder), else fixed. Not used without muscles.
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).

    Returns
    -------
    xarray.Dataset
        The settings combined (netCDF layout: gain, phase, spectra over setting and
        frequency); ``attrs["summary"]`` holds the trend numbers per setting as JSON.

    Examples
    --------
    >>> import tempfile
    >>> from pilotbdft.jobs._base import PILOT_SETTINGS
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = run_bdft(tempfile.mkdtemp(), [2.0], PILOT_SETTINGS[:1],
    ...               activations=Activations(a0=0.05))
    >>> ds["gain"].dims
    ('setting', 'frequency')
    """
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    outputs, act = Outputs.of(out), activations or Activations()
    name = outputs.model_name or "default"
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params, model)
    sweeps = open_sweeps(pm, outputs.folder, act, len(settings), freqs, sweep)
    pilots = [s for s in settings if s.pilot]
    bares = {i: _bare(s) for i, s in enumerate(settings) if not s.pilot}
    bare_ds = {}   # the bare stick needs no a0: swept while the activations are optimised
    optimising = bool(pending(pm, sweeps.a0_store, act.a0, _gains(pilots), act.method))

    def bare_sweep():
        runner = SweepRunner(build_pilot_model(params, with_pilot=False), sweeps.runner.sweep_options)
        for i, s in bares.items():
            bare_ds[i] = sweep_setting(runner, sweeps.store, s, sweeps.freqs, None, progress, name)
        if optimising:   # beside the optimisations (CasADi releases the GIL), before any
            # of them needs the graph lock for its sweep: the pilot's sweep functions
            # (~0.7 s) and the exports' imports (matplotlib ~0.5 s), off the critical path
            sweeps.runner.warm_up()
            from pilotbdft.plotting import bode, spectrogram  # noqa: F401

    def sweep_found(i, res):   # a setting's units, while the others are still optimised
        sweep_setting(sweeps.runner, sweeps.store, pilots[i], sweeps.freqs,
                      np.asarray(res.a0, float), progress, name)
    with native.beside(_compiled_beside(sweeps.runner) if optimising else ()):
        prefetch(pm, sweeps.a0_store, act.a0, _gains(pilots), act.method, progress,
                 side=bare_sweep if bares else None, then=sweep_found)
    results, summary = [], []
    for i, s in enumerate(settings):
        if s.pilot:
            ds, a, opt = pilot_setting(sweeps, s, act, progress, name)
            summary.append({"setting": s.label, **trend_numbers(ds), "a0": _named(ds, a),
                            "J": opt.J if opt else None, "a0_source": ds.attrs["a0_origin"]})
        else:
            ds = bare_ds[i]
            ds.attrs["model"] = name
            summary.append({"setting": ds.attrs["setting"], **trend_numbers(ds)})
        results.append(ds)
    return export_all(results, summary, sweeps.store, outputs)


# the unit of every number of a summary row (summary.json's "units", UDUNITS spellings of
# io.units.UNITS); a0 is keyed by muscle label; J is eq. (59) with the SI weights (io.units.COST_UNITS)
SUMMARY_UNITS = {"resonance_hz": "Hz", "peak_gain": "rad/(m/s^2)", "max_swept_gain": "rad/(m/s^2)",
                 "phase90_hz": "Hz", "peak_to_plateau": "1", "low_freq_hz": "Hz",
                 "low_freq_gain": "rad/(m/s^2)", "hd2_pct_below_1hz": "%",
                 "hd3_pct_below_1hz": "%", "a0": "1", "J": "rad^2*s"}


def _named(ds, a0):
    """The activations keyed by muscle label (MoBL-ARMS name), or None without muscles."""
    if a0 is None:
        return None
    a0 = np.asarray(a0, float).ravel()
    labels = (ds["muscle_label"].values if "muscle_label" in ds.coords
              else [f"muscle_{i + 1}" for i in range(a0.size)])
    return {str(k): float(v) for k, v in zip(labels, a0)}


EXPORTS = ("bdft.csv", "spectra.csv", "bdft.nc", "summary.json", "bdft.png", "spectrogram.png")
# the code that turns results into the export files: a change to it rewrites them
_EXPORT_CODE = ("jobs/bdft.py", "io/netcdf.py", "io/writers.py", "plotting/bode.py",
                "plotting/spectrogram.py", "plotting/_common.py")


def _exports_key(results, summary, model_name, paths):
    from pilotbdft import __version__
    from pilotbdft.io.store import file_digest
    root = Path(__file__).resolve().parents[1]
    return inputs_hash(kind="exports", data=[{"attrs": ds.attrs, **{k: v.values for k, v in
                                                                    ds.variables.items()}}
                                             for ds in results],
                       summary=summary, model=model_name, files=[str(p) for p in paths],
                       code=[file_digest(root / c) for c in _EXPORT_CODE], version=__version__)


def _intact(store, key, paths) -> bool:
    """Every export exists with the bytes recorded when it was written from these data."""
    from pilotbdft.io.store import file_digest
    hit = store.get(key)
    return hit is not None and all(p.is_file() and hit.record.get(str(p)) == file_digest(p)
                                   for p in paths)


def export_all(results, summary, store, outputs=None):
    """The exports of run_bdft next to the store (and the `Outputs`' exports; the plots
    unless `plots` is off), each renamed into place; skipped, with their imports
    (matplotlib, the netCDF writer), when every file is still as it was written from the
    same data by the same code (a rerun). Returns the settings combined (netCDF layout)."""
    from pilotbdft.io.netcdf import combine_settings
    outputs = outputs or Outputs(store.path.parent)
    model_name, exports = outputs.model_name or "default", outputs.exports
    folder = store.path.parent
    names = EXPORTS if outputs.plots else tuple(n for n in EXPORTS if not n.endswith(".png"))
    paths = [folder / n for n in names] + [Path(p) for p in exports]
    key = _exports_key(results, summary, model_name, paths)
    if _intact(store, key, paths):
        combined = combine_settings(results)
        combined.attrs.update(model=model_name, summary=json.dumps(summary, default=float))
        return combined
    export_tables(results, folder)
    combined = export_netcdf(results, folder / "bdft.nc", {"model": model_name})
    # strict (NaN, not evaluated, as null); an object, so it carries history and inputs hash
    write_json(folder / "summary.json", {"settings": summary, "units": SUMMARY_UNITS})
    if outputs.plots:   # matplotlib imported on the first figure
        _plot("bode", folder / "bdft.png", results)
        _plot("spectrogram", folder / "spectrogram.png", [r for r in results if int(r.attrs["pilot"])])
    combined.attrs["summary"] = json.dumps(summary, default=float)
    for path in exports:
        write(combined, path)
    store.delete(key)
    store.put(key, {str(p): file_digest(p) for p in paths}, kind="exports")
    return combined
