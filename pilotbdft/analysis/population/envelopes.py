"""BDFT over a population of pilots: one (pilot, setting) unit of work, envelopes and
global sensitivity (the chapter's conclusion: envelopes for designers, not one pilot's curve).

``run_pilot`` builds one sampled pilot (``analysis.population.sampling``), finds its activations (or
takes fixed ones) and sweeps the frequencies with the existing cycle-integrator sweep; any
failure (a pilot who cannot reach the grip, a solver error) comes back as a status and a
message, never as an exception, so one pilot cannot stop a population. Scheduling and the
store live in ``jobs.population``.
"""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass

import numpy as np
import xarray as xr

from pilotbdft.analysis.population.sampling import INPUTS, JOINTS
from pilotbdft.bondgraph.memo import forgetting
from pilotbdft.analysis.steady.sweep import Setting

__all__ = ["STATUS", "FACTORS", "PilotTask", "run_pilot", "run_pilots", "shared_runner",
           "envelope", "sensitivity", "top_feedthrough", "n_orders"]

STATUS = {"pending": 0, "ok": 1, "unreachable": 2, "failed": 3}
FACTORS = ("upper_arm_length_factor", "forearm_length_factor", "hand_length_factor",
           "trunk_length_factor", "upper_arm_mass_factor", "forearm_mass_factor",
           "hand_mass_factor", "strength_law_factor", "musculotendon_length_factor_mean",
           "posture_shoulder_flexion_deg", "posture_shoulder_adduction_deg",
           "posture_humeral_internal_rotation_deg", "posture_elbow_flexion_deg")
CYCLES, POINTS_PER_CYCLE = 4, 64  # the sweep's defaults (SweepRunner)


def n_orders() -> int:
    """Length of the stored response spectrum (rfft of the last CYCLES cycles)."""
    return CYCLES * POINTS_PER_CYCLE // 2 + 1


@dataclass(frozen=True)
class PilotTask:
    """One unit of work: pilot ``pilot`` (sample ``row``; None = the base pilot itself, the
    nominal curve) at ``setting`` (its kp and alpha are multiplied by the pilot's factors)."""
    pilot: int | None
    setting_index: int
    row: dict | None
    setting: Setting
    freqs: tuple
    a0: tuple | None = None
    base: tuple | str | None = None  # (input data, path), a TOML path, or None (bundled)
    strength_law: str = "mass^(2/3)"
    threads: int = 1
    shared_model: bool = True
    optimize: object = None  # OptimizeOptions of a0's optimisation (None: the defaults)


def _pilot_setting(task: PilotTask) -> Setting:
    s, row = task.setting, task.row or {}
    return Setting(kp=s.kp * float(row.get("kp_factor", 1.0)), kv=s.kv,
                   alpha=s.alpha * float(row.get("alpha_factor", 1.0)), amplitude=s.amplitude)


def _params(task: PilotTask):
    from pilotbdft.pilot.params import load_pilot_data
    from pilotbdft.pilot.scaling import base_document
    from pilotbdft.analysis.population.sampling import pilot_document
    raw0, path = base_document(task.base)
    if task.row is None:
        return load_pilot_data(raw0, path), {}
    raw, factors = pilot_document(task.row, (raw0, path), task.strength_law)
    return load_pilot_data(raw, path), factors


def _factors(params, factors: dict) -> dict:
    """All FACTORS; a pilot that was not scaled has factor 1 and the base posture."""
    out = {}
    for name in FACTORS:
        if name in factors:
            out[name] = float(factors[name])
        elif name.startswith("posture_"):
            out[name] = math.degrees(params.posture.angles[name[len("posture_"):-len("_deg")]])
        else:
            out[name] = 1.0
    return out


def run_pilot(task: PilotTask, base=None) -> dict:
    """BDFT of one (pilot, setting). Returns a dict with ``status`` (a STATUS key),
    ``message`` and, when ok, gain [rad/(m/s^2)], phase [deg], converged, cycles_used, hb_pin_exact and
    spectrum over the frequencies, the activations a0, the scaling factors, the time and
    ``model`` ("shared": the process's one symbolic model; "own": a model of this pilot).
    ``base`` replaces ``task.base`` (a scheduler ships the base document once, not per task)."""
    from dataclasses import replace
    from pilotbdft.pilot.scaling import UnreachableGrip
    if base is not None:
        task = replace(task, base=base)
    t0 = time.perf_counter()
    out = {"pilot": task.pilot, "setting": task.setting_index, "status": "ok", "message": ""}
    try:
        params, factors = _params(task)
        out["factors"] = _factors(params, factors)
        out.update(_sweep(params, task))
    except UnreachableGrip as exc:
        out.update(status="unreachable", message=str(exc))
    except Exception as exc:  # isolate: one failing pilot is reported, the others go on
        out.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    out["seconds"] = time.perf_counter() - t0
    return out


def run_pilots(tasks, base=None) -> list:
    """BDFT of several (pilot, setting) tasks, one after the other in this process: one
    unit of scheduled work, so that a worker runs many pilots per Dask task through the
    one shared model of its process (`shared_runner`: built and compiled at the first
    task, then only evaluated).

    Parameters
    ----------
    tasks : sequence of PilotTask
        The tasks, run in order.
    base : tuple or str, optional
        Replaces every task's ``base`` (as in `run_pilot`).

    Returns
    -------
    list of dict
        One `run_pilot` result per task, in the tasks' order (a failing pilot is a
        status in its own result; the others still run).

    Examples
    --------
    >>> run_pilots([])
    []
    """
    return [run_pilot(task, base) for task in tasks]


_SHARED: dict = {}  # per worker process: (base, threads) -> runner of the symbolic model


def shared_runner(base=None, threads: int = 1):
    """The sweep runner of one model whose data-file quantities are all symbolic parameters
    (``build_pilot_model(symbolic="all")``), compiled once per process and reused for every
    pilot: a pilot is a parameter vector, not a new model. ``base`` as in PilotTask."""
    import hashlib
    import json
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot_data
    from pilotbdft.pilot.scaling import base_document
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    raw, path = base_document(base)
    key = (hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest(), threads)
    if key not in _SHARED:
        pm = build_pilot_model(load_pilot_data(raw, path), symbolic="all")
        _SHARED[key] = SweepRunner(pm, SweepOptions(cycles=CYCLES, points_per_cycle=POINTS_PER_CYCLE, threads=threads))
    return _SHARED[key]


def _sweep(params, task: PilotTask) -> dict:
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.symbolic import model_quantities
    from pilotbdft.analysis.activations.optimize import optimize_activations
    from pilotbdft.analysis.activations.optimize import optimize_pilot
    from pilotbdft.analysis.activations.shared import NotShareable
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    setting = _pilot_setting(task)
    pm = build_pilot_model(params)  # numeric: this pilot's poses (and its own model's fallback)
    runner = shared_runner(task.base, task.threads) if task.shared_model else None
    values = model_quantities(params)
    # the shared model holds the base pilot's numbers wherever a quantity is not symbolic:
    # the "reference" reflex reading's l_op defaults are such numbers, so it runs per pilot
    shareable = (runner is not None and runner.pm.reflex_reference == "operating_point"
                 and set(values) == set(runner.pm.symbolic_paths))
    a0 = task.a0
    reflex = dict(kp=setting.kp, kv=setting.kv, alpha=setting.alpha, options=task.optimize)
    if a0 is None and shareable:   # eq. (59) on the shared model: one compiled J for all
        with contextlib.suppress(NotShareable):   # (else on its own model, below)
            a0 = optimize_pilot(runner.pm, pm, "gradient", **reflex).a0
    if a0 is None:
        a0 = optimize_activations(pm, "gradient", **reflex).a0
    a0 = np.asarray(a0, float)
    if shareable:
        model = "shared"
        # drop what the block kept for this pilot's point only: its linear-invariant
        # reduction (`reduction_for`, ~8 MB under a tuple key); no later pilot has that
        # point, and 500 pilots per worker would have held 4 GB
        with forgetting(runner.eq, drop=lambda key: isinstance(key, tuple)):
            ds = runner.run(setting, list(task.freqs), a0, pilot=(values, pm.initial_state(0.0)))
    else:  # per-pilot model (or a pilot whose quantities differ from the shared model's)
        model = "own"
        runner = SweepRunner(pm, SweepOptions(cycles=CYCLES, points_per_cycle=POINTS_PER_CYCLE, threads=task.threads))
        ds = runner.run(setting, list(task.freqs), a0)
    order = np.argsort(np.argsort(task.freqs))  # the sweep sorts; return in the task's order
    spec = np.full((len(task.freqs), n_orders()), np.nan)
    s = ds["spectrum"].values[order]
    spec[:, :min(s.shape[1], n_orders())] = s[:, :n_orders()]
    return {"gain": ds["gain"].values[order], "phase": ds["phase"].values[order],
            "converged": ds["converged"].values[order], "cycles_used": ds["cycles_used"].values[order],
            "hb_pin_exact": ds["hb_pin_exact"].values[order],
            "spectrum": spec, "a0": np.asarray(a0, float), "kp": setting.kp, "alpha": setting.alpha,
            "model": model}


# ---------------------------------------------------------------------------- statistics
def _loaded(ds: xr.Dataset) -> xr.Dataset:
    """The statistics' inputs in memory (the spectra stay on disk)."""
    return ds.drop_vars(["spectrum"], errors="ignore").load()


def _peaks(ds: xr.Dataset):
    """Resonance frequency [Hz] and peak gain over the frequency grid (grid maximum)."""
    g = ds["gain"].where(ds["status"] == STATUS["ok"])
    ok = g.notnull().any("frequency")
    i = g.fillna(-np.inf).argmax("frequency")
    res = ds["frequency"][i].where(ok)
    return res.drop_vars("frequency", errors="ignore"), g.max("frequency").where(ok)


def _quantiles(da: xr.DataArray, sel: np.ndarray, quantiles) -> xr.DataArray:
    """NaN-skipping quantiles over the selected pilots (NaN where none finished)."""
    import warnings
    da = da.transpose("pilot", ...)
    arr = da.values[sel]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN
        q = (np.nanquantile(arr, list(quantiles), axis=0) if arr.shape[0]
             else np.full((len(quantiles), *arr.shape[1:]), np.nan))
    coords = {d: da[d] for d in da.dims[1:] if d in da.coords}
    return xr.DataArray(q, dims=("quantile", *da.dims[1:]), coords={"quantile": list(quantiles), **coords})


def envelope(ds: xr.Dataset, quantiles=(0.05, 0.5, 0.95)) -> xr.Dataset:
    """Quantile bands over the pilots that finished (status ok), per setting and sex ('all'
    too): gain, phase, resonance frequency and peak gain; plus the pilot counts."""
    ds = _loaded(ds)
    res, peak = _peaks(ds)
    ok = ds["status"] == STATUS["ok"]
    groups = {"all": np.ones(ds.sizes["pilot"], bool)}
    groups.update({s: ds["sex"].values == s for s in ("f", "m")})
    parts = []
    for sex, sel in groups.items():
        sub = {"gain": ds["gain"], "phase": ds["phase"], "resonance_hz": res, "peak_gain": peak}
        q = xr.Dataset({k: _quantiles(v.where(ok), sel, quantiles) for k, v in sub.items()})
        q["n_pilots"] = ok.isel(pilot=np.flatnonzero(sel)).sum("pilot")
        parts.append(q.expand_dims(sex=[sex]))
    out = xr.concat(parts, "sex")
    for k, (unit, long_name) in _ENVELOPE_ATTRS.items():
        if k in out.variables:
            out[k].attrs = {"units": unit, "long_name": long_name}
    out.attrs.update(title="pilotbdft population envelope")
    return out


_ENVELOPE_ATTRS = {
    "gain": ("rad/(m/s^2)", "quantile of the lateral BDFT gain over the finished pilots"),
    "phase": ("degree", "quantile of the BDFT phase over the finished pilots"),
    "resonance_hz": ("Hz", "quantile of the resonance frequency over the finished pilots"),
    "peak_gain": ("rad/(m/s^2)", "quantile of the peak gain over the finished pilots"),
    "n_pilots": ("1", "number of pilots that finished (status ok)"),
    "sex": ("1", "pilot group: all, f (women), m (men)"),
    "quantile": ("1", "quantile level"),
    "setting": ("1", "setting index"), "frequency": ("Hz", "excitation frequency"),
    "setting_kp": ("1", "reflex gain on muscle stretch (eq. 57)"),
    "setting_kv": ("1", "reflex gain on muscle lengthening speed (eq. 57)"),
    "setting_alpha": ("1", "task factor on the stiffness and damping of the alpha joints"),
    "setting_amplitude": ("m/s^2", "lateral airframe acceleration amplitude")}


def _varied_inputs(ds: xr.Dataset) -> list:
    """The latent inputs that actually vary in this population (others carry no variance)."""
    spread = {"sex": 0 < ds.attrs.get("spread_female_share", 0.5) < 1 and ds.attrs.get("spread_anthropometry", 1),
              "stature": ds.attrs.get("spread_anthropometry", 1), "mass": ds.attrs.get("spread_anthropometry", 1),
              **{f"{j}_stiffness": ds.attrs.get("spread_stiffness_cv", 0) > 0 for j in JOINTS},
              "strength": ds.attrs.get("spread_strength_cv", 0) > 0,
              "kp": ds.attrs.get("spread_kp_cv", 0) > 0, "alpha": ds.attrs.get("spread_alpha_cv", 0) > 0}
    return [k for k in INPUTS if spread[k]]


def sensitivity(ds: xr.Dataset, M: int = 6) -> xr.Dataset:
    """First-order Sobol indices of resonance frequency and peak gain to the latent inputs
    (independent uniforms: sex, stature, mass given stature, per-joint stiffness, strength,
    kp, alpha), per setting, by RBD-FAST (SALib; Tarantola 2006, Plischke 2010), which
    estimates them from the population's own Latin-hypercube sample. Pilots that did not
    finish are left out (this biases the indices if many fail: count in ``n_pilots``)."""
    ds = _loaded(ds)
    from SALib.analyze import rbd_fast
    res, peak = _peaks(ds)
    names = _varied_inputs(ds)
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    X_all = ds["u"].sel(input=names).values
    S = np.full((2, ds.sizes["setting"], len(names)), np.nan)
    n_used = np.zeros(ds.sizes["setting"], int)
    for si in range(ds.sizes["setting"]):
        for oi, y in enumerate((res, peak)):
            Y = y.isel(setting=si).values
            keep = np.isfinite(Y)
            n_used[si] = int(keep.sum())
            if keep.sum() > 2 * M + 1 and np.ptp(Y[keep]) > 0:
                r = rbd_fast.analyze(problem, X_all[keep], Y[keep], M=M, print_to_console=False)
                S[oi, si] = np.asarray(r["S1"], float)
    return xr.Dataset({"S1": (("output", "setting", "input"), S, {"long_name": "first-order Sobol index (RBD-FAST)"}),
                       "n_pilots": ("setting", n_used)},
                      coords={"output": ["resonance_hz", "peak_gain"], "setting": ds["setting"].values,
                              "input": names})


def top_feedthrough(ds: xr.Dataset, setting: int = 0, k: int = 5):
    """The k pilots with the highest peak gain at ``setting`` (a pandas table with their
    sex, stature, mass and factors), and the Spearman rank correlation of peak gain with
    each pilot variable: the answer to 'which pilots feed through most'."""
    ds = _loaded(ds)
    import pandas as pd
    from scipy.stats import spearmanr
    res, peak = _peaks(ds)
    cols = ["sex", "stature", "mass", *[f"{j}_stiffness_factor" for j in JOINTS], "strength_factor",
            "kp_factor", "alpha_factor"]
    df = pd.DataFrame({c: ds[c].values for c in cols}, index=ds["pilot"].values)
    df["peak_gain"] = peak.isel(setting=setting).values
    df["resonance_hz"] = res.isel(setting=setting).values
    ok = df.dropna(subset=["peak_gain"])
    rho = {}
    for c in cols:
        x = (ok[c] == "f").astype(float) if c == "sex" else ok[c]
        rho[c] = float(spearmanr(x, ok["peak_gain"])[0]) if len(ok) > 2 and np.ptp(x) > 0 else float("nan")
    return ok.sort_values("peak_gain", ascending=False).head(k), pd.Series(rho, name="spearman_peak_gain")
