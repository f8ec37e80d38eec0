"""The BDFT job: for every setting, activations, equilibrium and the frequency sweep,
each finished unit committed to the output folder's result store; then the exports
(bdft.csv, spectra.csv, bdft.nc, summary.json, bdft.png, spectrogram.png), each written to a
temporary name and renamed.

A unit (the equilibrium of a setting, or one frequency of one setting: fit row and spectrum
together) is keyed by a hash of everything that determines it: the model (data file bytes,
resolved values, build options), the setting (kp, kv, alpha, amplitude, pilot), a0, the
frequency, the sweep options (tolerances, cycles, grid) and NUMERICS_REVISION. A rerun with
the same inputs reuses every unit; any change recomputes exactly the units it touches.
"""
from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis import interrupt
from ..analysis.sweep import (BDFT_COLUMNS, NUMERICS_REVISION, Setting, SweepIO, SweepOptions,
                              SweepRunner, freq_key,
                              sweep_memory_bytes, trend_numbers, unique_freqs)
from ..io.store import file_digest, inputs_hash
from ..io.writers import write
from ..io.files import atomic_path, atomic_text
from ._base import check_memory, model_identity, no_progress, open_store
from .activations import activations, pending, prefetch

__all__ = ["run_bdft", "sweep_setting", "check_sweep_memory", "export_tables", "export_netcdf",
           "DEFAULT_SETTINGS", "prefetch", "prepare_sweeps", "open_sweeps", "pilot_setting", "export_all", "EXPORTS"]

DEFAULT_SETTINGS = ((0.5, 1.0), (1.25, 5.0))   # the chapter's (kp, alpha) pairs of Fig. 3-17


def _unit_key(ident, setting, a0, runner, freq=None, kind="bdft"):
    return inputs_hash(kind=kind, model=ident, setting=dataclasses.asdict(setting),
                       a0=None if a0 is None else np.asarray(a0, float),
                       sweep=runner.options if kind == "bdft" else None,
                       freq=freq, numerics=NUMERICS_REVISION)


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
    from ..io.netcdf import combine_settings, write_netcdf
    combined = combine_settings(results)
    write_netcdf(combined, path, attrs)
    return combined


def _plot(fn, path, *args, **kw):
    with atomic_path(path) as tmp:
        fn(*args, tmp, **kw)


def pilot_setting(runner, store, a0_store, setting, freqs, a0, method="gradient",
                  progress=no_progress, model_name="default"):
    """One pilot setting: its activations (given, or optimised and cached in `a0_store`),
    its sweep through the store, a0 and its origin recorded. Returns (ds, a0, OptimResult
    or None)."""
    from ..io.netcdf import with_activations
    pm = runner.pm
    a, opt = (activations(pm, a0, a0_store, setting.kp, setting.kv, setting.alpha, method,
                          progress) if pm.muscles else (None, None))
    ds = sweep_setting(runner, store, setting, freqs, a, progress, model_name)
    ds.attrs.update(model=model_name,
                    a0_origin="optimised" if opt else "given" if a is not None else "none (no muscles)")
    if a is not None:
        ds = with_activations(ds, a, pm.params.enabled_muscles)
    return ds, a, opt


def open_sweeps(pm, out, cache, n_sweeps, freqs, **runner_options):
    """The memory check, the frequencies without repeats, the runner, the result store
    (and the one holding a0). Returns (freqs, runner, store, a0_store)."""
    check_sweep_memory(pm.equations().nx, n_sweeps, np.unique(freqs).size)
    store = open_store(out)
    a0_store = open_store(cache, "--cache") if cache else store
    return unique_freqs(freqs), SweepRunner(pm, SweepOptions(**runner_options)), store, a0_store


def prepare_sweeps(pm, out, cache, a0, triples, freqs, method="gradient", progress=no_progress,
                   extra_sweeps=0, **runner_options):
    """The common start of a sweep job: `open_sweeps`, and the activations of every
    (kp, kv, alpha) in `triples` optimised up front (in parallel). Returns (freqs, runner,
    store, a0_store)."""
    freqs, runner, store, a0_store = open_sweeps(pm, out, cache, len(triples) + extra_sweeps,
                                                 freqs, **runner_options)
    prefetch(pm, a0_store, a0, triples, method, progress)
    return freqs, runner, store, a0_store


def run_bdft(out, freqs, settings=DEFAULT_SETTINGS, kv=0.0, amplitude=1.0, a0=None,
             params=None, reflex_input="stretch", tol=1e-3, method="gradient", bare=True,
             cache=None, model_name="default", max_cycles=400, progress=no_progress,
             muscles=True, solver="periodic", axis="lateral", muscle_law="chapter",
             exports=()) -> xr.Dataset:
    """BDFT for every (kp, alpha) in `settings` (and the bare stick), resumable through the
    result store in `out`. a0: None (optimise, cached in the store of `cache` or `out`), a
    value, a list, or a file. `muscles=False`: the passive arm (no a0). `solver`: steady
    states by "marching" or "periodic" (harmonic balance). `axis`: a registered excitation
    axis (`analysis.excitation`, default lateral); `muscle_law`: a registered muscle law
    (`physiology.laws`); `exports`: further files to write the combined result to, in the
    format of their suffix (`io.writers`). Returns the settings combined (netCDF layout)."""
    from ..pilot.assembly import build_pilot_model
    from ..pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    pm = build_pilot_model(params, reflex_input=reflex_input, muscles=muscles,
                           muscle_law=muscle_law)
    freqs, runner, store, a0_store = open_sweeps(
        pm, out, cache, len(settings) + int(bare), freqs, tol=tol, max_cycles=max_cycles,
        solver=solver, axis=axis)
    bare_ds = []   # the bare stick needs no a0: swept while the activations are optimised
    gains = [(kp, kv, alpha) for kp, alpha in settings]
    optimising = bool(pending(pm, a0_store, a0, gains, method))

    def bare_sweep():
        bare_runner = SweepRunner(build_pilot_model(params, with_pilot=False),
                                  SweepOptions(tol=tol, max_cycles=max_cycles, solver=solver,
                                               axis=axis))
        bare_ds.append(sweep_setting(bare_runner, store, Setting(0.0, 0.0, 1.0, amplitude, False),
                                     freqs, None, progress, model_name))
        if optimising:   # beside the optimisations (CasADi releases the GIL), before any
            # of them needs the graph lock for its sweep: the pilot's sweep functions
            # (~0.7 s) and the exports' imports (matplotlib ~0.5 s), off the critical path
            runner.warm_up()
            from ..plotting import bode, spectrogram  # noqa: F401

    def sweep_found(i, res):   # a setting's units, while the others are still optimised
        s = Setting(settings[i][0], kv, settings[i][1], amplitude, True)
        sweep_setting(runner, store, s, freqs, np.asarray(res.a0, float), progress, model_name)
    prefetch(pm, a0_store, a0, gains, method, progress, side=bare_sweep if bare else None,
             then=sweep_found)
    results, summary = [], []
    for kp, alpha in settings:
        s = Setting(kp, kv, alpha, amplitude, True)
        ds, a, opt = pilot_setting(runner, store, a0_store, s, freqs, a0, method, progress,
                                   model_name)
        results.append(ds)
        summary.append({"setting": s.label, **trend_numbers(ds),
                        "a0": None if a is None else np.asarray(a).tolist(),
                        "J": opt.J if opt else None, "a0_source": ds.attrs["a0_origin"]})
    if bare:
        ds = bare_ds[0]
        ds.attrs["model"] = model_name
        results.append(ds)
        summary.append({"setting": ds.attrs["setting"], **trend_numbers(ds)})
    return export_all(results, summary, store, model_name, exports)


EXPORTS = ("bdft.csv", "spectra.csv", "bdft.nc", "summary.json", "bdft.png", "spectrogram.png")
# the code that turns results into the export files: a change to it rewrites them
_EXPORT_CODE = ("jobs/bdft.py", "io/netcdf.py", "io/writers.py", "plotting/bode.py",
                "plotting/spectrogram.py", "plotting/_common.py")


def _exports_key(results, summary, model_name, paths):
    from .. import __version__
    from ..io.store import file_digest
    root = Path(__file__).resolve().parents[1]
    return inputs_hash(kind="exports", data=[{"attrs": ds.attrs, **{k: v.values for k, v in
                                                                    ds.variables.items()}}
                                             for ds in results],
                       summary=summary, model=model_name, files=[str(p) for p in paths],
                       code=[file_digest(root / c) for c in _EXPORT_CODE], version=__version__)


def _intact(store, key, paths) -> bool:
    """Every export exists with the bytes recorded when it was written from these data."""
    from ..io.store import file_digest
    hit = store.get(key)
    return hit is not None and all(p.is_file() and hit.record.get(str(p)) == file_digest(p)
                                   for p in paths)


def export_all(results, summary, store, model_name="default", exports=()):
    """The exports of run_bdft next to the store (and `exports`), each renamed into place;
    skipped, with their imports (matplotlib, the netCDF writer), when every file is still
    as it was written from the same data by the same code (a rerun). Returns the settings
    combined (netCDF layout)."""
    from ..io.netcdf import combine_settings
    folder = store.path.parent
    paths = [folder / n for n in EXPORTS] + [Path(p) for p in exports]
    key = _exports_key(results, summary, model_name, paths)
    if _intact(store, key, paths):
        combined = combine_settings(results)
        combined.attrs.update(model=model_name, summary=json.dumps(summary, default=float))
        return combined
    from ..plotting import bode, spectrogram
    export_tables(results, folder)
    combined = export_netcdf(results, folder / "bdft.nc", {"model": model_name})
    atomic_text(folder / "summary.json", json.dumps(summary, indent=2, default=float))
    _plot(bode, folder / "bdft.png", results)
    _plot(spectrogram, folder / "spectrogram.png", [r for r in results if int(r.attrs["pilot"])])
    combined.attrs["summary"] = json.dumps(summary, default=float)
    for path in exports:
        write(combined, path)
    store.delete(key)
    store.put(key, {str(p): file_digest(p) for p in paths}, kind="exports")
    return combined
