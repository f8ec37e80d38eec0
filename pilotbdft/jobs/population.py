"""Population job: (pilot, setting) tasks on Dask, results in a resumable Zarr store.

The store (``population.zarr``, Zarr format 2, opens with ``xarray.open_zarr``) holds the
sample (sex, stature, mass, scatter factors, latent uniforms, seed), and over
pilot x setting x frequency the gain, phase, convergence, cycles, whether harmonic balance
held the conserved quantities exactly (``hb_pin_exact``) and response spectra, plus
a0, scaling factors, status and message per (pilot, setting), and the nominal (base) pilot
per setting. Every array is chunked one (pilot, setting) per chunk; a finished task writes
its region and then its status, so a run killed at any point leaves finished tasks complete
and the rest pending, and a rerun computes only the pending ones. A store made with other
inputs is refused rather than mixed.

Execution: a ``dask.distributed`` LocalCluster (processes, one thread per worker, CasADi map
threads = cores // workers, so workers x threads <= cores) unless ``scheduler`` is given: a
scheduler address, or "inline" to run the tasks one by one in this process. On Dask, a
Dask task runs several consecutive pilots of one setting (``Execution.batch``) through the
worker's one shared model, and each pilot's result is stored as it arrives. Ctrl-C: the
cluster's threads and workers start with SIGINT blocked, so only this process sees it; it
closes the client and then the cluster (no worker is left, no connection-closed trace) and
the caller names the store a rerun continues from.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded, run_attrs
from pilotbdft.analysis import interrupt
from pilotbdft.analysis.population.envelopes import (FACTORS, STATUS, PilotTask, n_orders, run_pilot,
                                                     run_pilots)
from pilotbdft._code import source_hash
from pilotbdft.analysis.steady.sweep import Setting
from pilotbdft.io.store import inputs_hash
from pilotbdft.jobs._base import BasePilot
from pilotbdft.pilot.reader import input_data

__all__ = ["population_job", "Execution", "open_population", "StoreMismatch"]

ZARR_FORMAT = 2
MESSAGE_LEN = 300
# the store's variables: bump when one is added or changes meaning (2: hb_pin_exact; 3: the
# nominal pilot's converged and hb_pin_exact), so a store of an older layout is refused
# instead of failing at its first write
LAYOUT = 3


class StoreMismatch(ValueError):
    """An existing store was made with other inputs (sample, settings, frequencies, a0, data)
    or by a pilotbdft with other source code or another store layout."""


def _inputs_hash(sample: xr.Dataset, settings, freqs, a0, base, strength_law) -> str:
    return inputs_hash(kind="population", data=base[0], latent=sample["u"].values,
                       freqs=np.asarray(freqs, float), settings=list(settings),
                       a0=None if a0 is None else np.asarray(a0, float), strength_law=strength_law,
                       sample=dict(sample.attrs), code=source_hash(__name__), layout=LAYOUT)


def _template(sample, settings, freqs, n_muscles, inputs_hash, a0) -> xr.Dataset:
    P, S, F, O = sample.sizes["pilot"], len(settings), len(freqs), n_orders()
    nan = lambda *shape: np.full(shape, np.nan)
    dims3 = ("pilot", "setting", "frequency")
    ds = sample.copy()
    ds["sex"] = ds["sex"].astype("<U1")
    results = {
        "gain": (dims3, nan(P, S, F), {"units": "rad/(m/s^2)"}),
        "phase": (dims3, nan(P, S, F), {"units": "degree"}),
        "converged": (dims3, np.zeros((P, S, F), "i1")),
        "cycles_used": (dims3, nan(P, S, F)),
        "hb_pin_exact": (dims3, nan(P, S, F), {"units": "1", "long_name": (
            "harmonic balance: 1 = conserved quantities held exactly (invariant leaf), "
            "0 = to second order (drift pin); NaN: marched or not computed")}),
        "spectrum": ((*dims3, "order"), nan(P, S, F, O), {"units": "rad"}),
        "a0": (("pilot", "setting", "muscle"), nan(P, S, n_muscles), {"units": "1"}),
        "pilot_kp": (("pilot", "setting"), nan(P, S)), "pilot_alpha": (("pilot", "setting"), nan(P, S)),
        **{f: (("pilot", "setting"), nan(P, S)) for f in FACTORS},
        "seconds": (("pilot", "setting"), nan(P, S), {"units": "s"}),
        "status": (("pilot", "setting"), np.zeros((P, S), "i1"),
                   {"flag_values": list(STATUS.values()), "flag_meanings": " ".join(STATUS)}),
        "message": (("pilot", "setting"), np.full((P, S), "", f"<U{MESSAGE_LEN}")),
        "nominal_gain": (("setting", "frequency"), nan(S, F), {"units": "rad/(m/s^2)"}),
        "nominal_phase": (("setting", "frequency"), nan(S, F), {"units": "degree"}),
        "nominal_converged": (("setting", "frequency"), np.zeros((S, F), "i1")),
        "nominal_hb_pin_exact": (("setting", "frequency"), nan(S, F), {"units": "1"}),
        "nominal_status": ("setting", np.zeros(S, "i1")),
        "nominal_message": ("setting", np.full(S, "", f"<U{MESSAGE_LEN}")),
    }
    clash = set(results) & set(ds.data_vars)
    if clash:  # a result must never overwrite a sampled variable
        raise ValueError(f"sample variables {sorted(clash)} clash with result names")
    ds = ds.assign(results)
    ds = ds.assign_coords(
        setting=np.arange(S), frequency=("frequency", np.asarray(freqs, float), {"units": "Hz"}),
        order=("order", np.arange(O) / 4.0, {"long_name": "response / excitation frequency"}),
        muscle=np.arange(n_muscles),
        setting_kp=("setting", [float(s.kp) for s in settings]), setting_kv=("setting", [float(s.kv) for s in settings]),
        setting_alpha=("setting", [float(s.alpha) for s in settings]),
        setting_amplitude=("setting", [float(s.amplitude) for s in settings], {"units": "m/s^2"}))
    ds.attrs.update(run_attrs(), inputs_hash=inputs_hash, title="pilotbdft population BDFT",
                    a0_origin="optimised per pilot and setting" if a0 is None else "fixed")
    return ds


def _encoding(ds: xr.Dataset) -> dict:
    enc = {}
    for name, v in ds.data_vars.items():
        enc[name] = {"chunks": tuple(1 if d in ("pilot", "setting") else ds.sizes[d] for d in v.dims)}
    return enc


def open_population(path) -> xr.Dataset:
    """The population store as an xarray Dataset (lazy)."""
    return xr.open_zarr(path, consolidated=False)


def _prepare(path: Path, sample, settings, freqs, a0, base, strength_law, n_muscles):
    key = _inputs_hash(sample, settings, freqs, a0, base, strength_law)
    if path.exists():
        old = open_population(path)
        if old.attrs.get("inputs_hash") != key:
            raise StoreMismatch(f"{path} holds a population made with other inputs (sample, settings, "
                                "frequencies, a0 or data file) or by a pilotbdft with other source code or "
                                "store layout; choose another --out or delete it")
        return old
    tmpl = _template(sample, settings, freqs, n_muscles, key, a0)
    import shutil
    tmp = path.with_name(path.name + ".creating")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmpl.to_zarr(tmp, mode="w", compute=True, encoding=_encoding(tmpl), zarr_format=ZARR_FORMAT,
                     consolidated=False)
        tmp.rename(path)  # the store appears complete or not at all
    except BaseException:   # Ctrl-C or a failed write: no half-made store is left
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return open_population(path)


def _write(path: Path, res: dict) -> None:
    """Write one finished task's region; the status goes last (it marks the region done).
    Straight into the store's Zarr arrays (their dtypes and chunks are the template's):
    xarray's region writes took 0.1-0.3 s a task at load 3-4, these 0.07 s."""
    import zarr
    g = zarr.open_group(str(path), mode="r+", zarr_format=ZARR_FORMAT)
    p, s, status = res["pilot"], res["setting"], STATUS[res["status"]]
    msg = np.array(res.get("message", "")[:MESSAGE_LEN], f"<U{MESSAGE_LEN}")
    if p is None:  # the nominal pilot
        g["nominal_message"][s] = msg
        if status == STATUS["ok"]:
            g["nominal_gain"][s] = np.asarray(res["gain"], float)
            g["nominal_phase"][s] = np.asarray(res["phase"], float)
            g["nominal_converged"][s] = np.asarray(res["converged"], "i1")
            g["nominal_hb_pin_exact"][s] = np.asarray(res["hb_pin_exact"], float)
        g["nominal_status"][s] = status
        return
    g["message"][p, s] = msg
    g["seconds"][p, s] = float(res["seconds"])
    for f, v in res.get("factors", {}).items():
        g[f][p, s] = float(v)
    if status == STATUS["ok"]:
        for name in ("gain", "phase", "cycles_used", "hb_pin_exact", "spectrum", "a0"):
            g[name][p, s] = np.asarray(res[name], float)
        g["converged"][p, s] = np.asarray(res["converged"], "i1")
        g["pilot_kp"][p, s], g["pilot_alpha"][p, s] = float(res["kp"]), float(res["alpha"])
    g["status"][p, s] = status


def _tasks(store: xr.Dataset, sample, settings, freqs, a0, base, strength_law, threads, shared):
    status = store["status"].values
    rows = [{k: sample[k].values[i].item() for k in sample.data_vars if sample[k].dims == ("pilot",)}
            for i in range(sample.sizes["pilot"])]
    common = dict(freqs=tuple(float(f) for f in freqs), a0=None if a0 is None else tuple(map(float, a0)),
                  base=(base[0], str(base[1])), strength_law=strength_law, threads=threads,
                  shared_model=shared)
    todo = [PilotTask(None, s, None, settings[s], **common)
            for s in range(len(settings)) if store["nominal_status"].values[s] == STATUS["pending"]]
    todo += [PilotTask(p, s, rows[p], settings[s], **common)
             for p in range(len(rows)) for s in range(len(settings)) if status[p, s] == STATUS["pending"]]
    return todo


@dataclass(frozen=True)
class Execution:
    """Where and how the population's tasks run.

    Parameters
    ----------
    workers : int, optional
        LocalCluster worker processes (default: one per core).
    scheduler : str, optional
        A Dask scheduler address, or "inline" (no Dask: the tasks one by one in this
        process); default a LocalCluster.
    threads : int, optional
        CasADi map threads per task over its frequencies (default: cores // workers
        locally, every core inline, 1 on a remote scheduler).
    shared_model : bool
        One compiled model with symbolic data-file quantities per worker (else one model
        per pilot).
    batch : int, optional
        Pilots per Dask task, of one setting and consecutive (default: about four tasks
        per worker, at most BATCH_MAX pilots each). Inline, the tasks run one by one
        either way.
    progress : bool or callable
        A tqdm bar on stderr (True), none (False), or a factory ``progress(total, desc,
        unit)`` of progress objects (the CLI's: a bar on a terminal, plain lines otherwise).

    Examples
    --------
    >>> Execution(scheduler="inline").shared_model
    True
    """
    workers: int | None = None
    scheduler: str | None = None
    threads: int | None = None
    shared_model: bool = True
    progress: object = True
    batch: int | None = None


@recorded("population_job")
def population_job(sample: xr.Dataset, settings, freqs, out, *, a0=None, base=None,
                   execution=None, on_result=None) -> xr.Dataset:
    """Run (or resume) the population BDFT into ``out``/population.zarr.

    Parameters
    ----------
    sample : xarray.Dataset
        The pilots (`analysis.population.sampling.sample_population`).
    settings : sequence of Setting
        The settings every pilot is swept at (its kp and alpha times its factors).
    freqs : array_like
        Excitation frequencies, Hz.
    out : str or Path
        The output folder.
    a0 : sequence of float, optional
        Activations of every pilot, one per muscle (default: optimised per pilot and
        setting).
    base : BasePilot, optional
        The base pilot and the strength law of the sample (default `BasePilot()`).
    execution : Execution, optional
        Workers, scheduler, threads, shared model and progress bar.
    on_result : callable, optional
        Called with every finished task's result (after it is stored).

    Returns
    -------
    xarray.Dataset
        The store, opened lazily (`open_population`).

    Examples
    --------
    >>> import tempfile
    >>> from pilotbdft.analysis.population.sampling import sample_population
    >>> from pilotbdft.analysis.steady.sweep import Setting
    >>> ds = population_job(sample_population(1), [Setting()], [2.0], tempfile.mkdtemp(),
    ...                     a0=[0.05] * 16, execution=Execution(scheduler="inline", progress=False))
    >>> ds.sizes["pilot"], ds.sizes["setting"]
    (1, 1)
    """
    settings = [s if isinstance(s, Setting) else Setting(*s) for s in settings]
    for s in settings:
        s.check()
    run = execution or Execution()
    cores = os.cpu_count() or 1
    if run.workers is not None and (not isinstance(run.workers, int) or run.workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {run.workers!r}")
    if run.batch is not None and (not isinstance(run.batch, int) or run.batch < 1):
        raise ValueError(f"batch must be an integer >= 1, got {run.batch!r}")
    base = base or BasePilot()
    params = base.load()
    n_muscles = len(params.enabled_muscles)
    doc = (input_data(params), str(params.path))
    if a0 is not None and len(a0) != n_muscles:
        raise ValueError(f"a0 needs {n_muscles} activations, got {len(a0)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "population.zarr"
    store = _prepare(path, sample, settings, freqs, a0, doc, base.strength_law, n_muscles)
    n_workers = run.workers or cores
    threads = run.threads
    if threads is None:
        threads = {None: max(1, cores // n_workers), "inline": cores}.get(run.scheduler, 1)
    todo = _tasks(store, sample, settings, freqs, a0, doc, base.strength_law, threads,
                  run.shared_model)
    results = _execute(todo, run.scheduler, n_workers, run.progress, run.batch)
    try:
        for res in results:
            _write(path, res)
            if on_result:
                on_result(res)
    except KeyboardInterrupt:   # the caller reports it: the watchdog stands down
        interrupt.reported()
        raise
    finally:
        results.close()   # the cluster stops now, wherever Ctrl-C landed
    return open_population(path)


def _bar(total, progress):
    if callable(progress):
        return progress(total, "pilot x setting", "task")
    from tqdm import tqdm
    import sys
    return tqdm(total=total, desc="pilot x setting", unit="task", file=sys.stderr,
                disable=not progress)


BATCH_MAX = 16   # pilots per Dask task at most (a killed worker loses at most these)


def _batches(todo, n_workers, size=None) -> list:
    """The tasks in groups for the Dask tasks: the nominal pilot's alone, the sampled
    pilots' of one setting in runs of consecutive pilots of at most `size` (default:
    about four groups per worker, at most BATCH_MAX), so a worker runs many pilots per
    Dask task on its one shared model and the groups still balance over the workers."""
    if size is None:
        size = int(np.clip(np.ceil(len(todo) / (4 * n_workers)), 1, BATCH_MAX))
    groups, runs = [[t] for t in todo if t.pilot is None], {}
    for t in sorted((t for t in todo if t.pilot is not None), key=lambda t: (t.setting_index, t.pilot)):
        run = runs.get(t.setting_index)
        if run is None or len(run) == size or run[-1].pilot != t.pilot - 1:
            run = runs[t.setting_index] = []
            groups.append(run)
        run.append(t)
    return groups


def _execute(todo, scheduler, n_workers, progress, batch=None):
    """Yield task results as they finish (inline, on a LocalCluster, or on a scheduler:
    there many pilots per Dask task, `_batches`). On Ctrl-C the progress bar closes
    first, then the client and the cluster."""
    if not todo:
        return
    if scheduler == "inline":
        with _bar(len(todo), progress) as bar:
            for task in todo:
                yield run_pilot(task)
                bar.update(1)
        return
    from dask.distributed import as_completed
    from multiprocessing import resource_tracker
    client = cluster = None
    ours = getattr(resource_tracker._resource_tracker, "_fd", 0) is None   # started below
    try:
        with _bar(len(todo), progress) as bar:
            with _sigint_blocked():   # the cluster's threads and workers never see Ctrl-C
                cluster, client = _connect(scheduler, n_workers)
            base, = client.scatter([todo[0].base], broadcast=True)  # one copy per worker
            futures = {}
            for group in _batches(todo, n_workers, batch):
                t = group[0]
                key = f"pilots-{t.pilot}-{len(group)}-setting-{t.setting_index}-{os.getpid()}"
                futures[client.submit(run_pilots, [replace(g, base=None) for g in group], base,
                                      pure=False, key=key)] = group
            for fut in as_completed(futures):
                for res in _results_of(fut, futures[fut]):
                    yield res
                    bar.update(1)
    except KeyboardInterrupt:   # before the shutdown below, which takes seconds
        interrupt.reported()
        raise
    finally:
        _shutdown(client, cluster)
        if ours:   # the tracker `_sigint_blocked` started ends with the job, not after it
            _stop_tracker(resource_tracker)


def _stop_tracker(resource_tracker) -> None:
    """Stop multiprocessing's resource tracker and wait for it (it would otherwise see
    this process end and exit a moment after it: a process outliving the job)."""
    with contextlib.suppress(Exception):
        resource_tracker._resource_tracker._stop()


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT blocked in this thread while the cluster starts: every thread and worker
    process it starts inherits the mask, so a Ctrl-C of the terminal (sent to the whole
    process group) reaches only this process, which stops the cluster in order. A Ctrl-C
    meanwhile is raised when the block ends (or, if a thread started earlier takes it, as
    soon as Python runs its handler). The resource tracker starts
    first: its start unblocks SIGINT in the thread that starts it (the cluster's loop)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from multiprocessing import resource_tracker
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _connect(scheduler, n_workers):
    """(LocalCluster or None, Client) for the scheduler option."""
    from dask.distributed import Client, LocalCluster
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.CRITICAL)
    return cluster, Client(cluster if cluster is not None else scheduler)


CLOSE_S = 10.0   # seconds the client and the cluster get to close (then workers get SIGTERM)


def _shutdown(client, cluster) -> None:
    """Close the client, then the cluster (its workers, then its scheduler), each within
    CLOSE_S; the connection-closed messages of an orderly shutdown are not shown."""
    quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [q.level for q in quiet]
    for q in quiet:
        q.setLevel(logging.CRITICAL + 1)
    try:
        with contextlib.suppress(Exception):
            if client is not None:
                client.close(timeout=CLOSE_S)
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close(timeout=CLOSE_S)
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)


def _results_of(fut, group) -> list:
    """A future's results, or a 'failed' record per task if the worker itself died."""
    try:
        return fut.result()
    except Exception as exc:  # worker crash, lost task: report for these pilots only
        return [{"pilot": t.pilot, "setting": t.setting_index, "status": "failed",
                 "message": f"worker error: {type(exc).__name__}: {exc}", "seconds": float("nan")}
                for t in group]
