"""Job: pilot-vehicle coupling (PAO) margins over a sampled pilot population.

Each pilot of an `analysis.population.sampling` sample is built from its own parameters (ANSUR II
stature and mass, stiffness and strength scatter, its kp and alpha factors), linearised at
the operating point of the setting (`jobs.linearize.pilot_statespace`, minimal
realisation, lateral and vertical inputs), closed with the vehicle, and judged by the
closed-loop eigenvalues (`analysis.loop.distribution`). Only the linear model is used,
so a pilot costs a few seconds.

Activations a0 (`activations.a0`):
* None (default): the base pilot's eq. (59) optimum for the nominal setting, found once
  and kept in the result store, given to every pilot (assumption: a pilot holds the stick
  with the same activation pattern; optimising each pilot costs minutes per pilot);
* "per-pilot": eq. (59) optimised for every pilot (cached per pilot model);
* a value, comma list or file as in `jobs.activations`: fixed for every pilot.

Each finished pilot is one unit of the output folder's result store (keyed by the pilot's
model, setting, a0 and vehicle), so a rerun or an interrupted run computes only the
missing pilots. Writes population_margins.nc (per pilot), population_margins.csv,
population_margins.json (counts, unstable fraction with its confidence interval,
quantiles, the base pilot's own margins) and population_margins.png.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.analysis.loop.distribution import MARGIN_VARIABLES, QUANTILES, distribution, pilot_verdict
from pilotbdft.io.files import json_ready
from pilotbdft.pilot.reader import input_data

__all__ = ["rpc_population"]

SAMPLE_VARS = ("sex", "stature", "mass", "shoulder_stiffness_factor", "elbow_stiffness_factor",
               "wrist_stiffness_factor", "strength_factor", "kp_factor", "alpha_factor")


def _vehicle_identity(veh) -> dict:
    s = veh.sys
    return {"A": np.asarray(s.A, float), "B": np.asarray(s.B, float), "C": np.asarray(s.C, float),
            "D": np.asarray(s.D, float), "outputs": list(s.output_labels), "gearing": veh.gearing}


def _one_pilot(params, setting, a0, veh, store, cache) -> dict:
    """Margins and verdict of one pilot (cached in `store` when given)."""
    from pilotbdft.analysis.loop.margins import loop_transfer
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.jobs._base import model_identity
    from pilotbdft.jobs.activations import Activations
    from pilotbdft.jobs.linearize import LOOP_PILOT, pilot_statespace
    pm = build_pilot_model(params)
    s, key = setting, None
    if store is not None:
        from pilotbdft._code import source_hash
        from pilotbdft.io.store import inputs_hash
        key = inputs_hash(kind="rpc_pilot", code=source_hash(__name__),
                          model=model_identity(pm), kp=s.kp,
                          alpha=s.alpha, kv=s.kv,
                          a0=a0 if isinstance(a0, (str, float, int, type(None))) else list(a0),
                          vehicle=_vehicle_identity(veh))
        hit = store.get(key)
        if hit is not None:
            return hit.record
    P, a0v, origin = pilot_statespace(pm, s, Activations(a0), cache, LOOP_PILOT)
    rec = dict(pilot_verdict(loop_transfer(P, veh.sys)), a0_origin=origin,
               a0=None if a0v is None else [float(v) for v in a0v])
    if key is not None:
        store.put(key, rec, kind="rpc_pilot")
    return rec


def _evaluate(row, setting, a0, veh, base, stores, strength_law="mass^(2/3)") -> dict:
    """One sampled pilot (`row` None: the base pilot itself) at its own kp and alpha (the
    setting's times its factors); `stores`: (result store or None, a0 folder). Status ok /
    unreachable / failed, never an exception."""
    from pilotbdft.analysis.population.sampling import build_pilot
    from pilotbdft.pilot.params import load_pilot_data
    from pilotbdft.pilot.scaling import UnreachableGrip
    t0 = time.perf_counter()
    row = row or {}
    own = replace(setting, kp=setting.kp * float(row.get("kp_factor", 1.0)),
                  alpha=setting.alpha * float(row.get("alpha_factor", 1.0)))
    out = {"status": "ok", "message": "", "kp": own.kp, "alpha": own.alpha}
    try:
        params = build_pilot(row, base, strength_law) if row else load_pilot_data(*base)
        out.update(_one_pilot(params, own, a0, veh, *stores))
    except UnreachableGrip as exc:
        out.update(status="unreachable", message=str(exc))
    except KeyboardInterrupt:
        raise
    except Exception as exc:   # one failing pilot is reported, the others go on
        out.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    out["seconds"] = time.perf_counter() - t0
    return out


def _rows(sample):
    return [{k: sample[k].values[i].item() for k in sample.data_vars if sample[k].dims == ("pilot",)}
            for i in range(sample.sizes["pilot"])]


def _dataset(sample, results, veh) -> xr.Dataset:
    num = lambda k: np.array([r.get(k, np.nan) for r in results], float)
    units = {**MARGIN_VARIABLES, "critical_gearing": veh.gearing_unit, "phase_margin": "deg"}
    for r in results:
        if "gain_margin" in r:
            r["critical_gearing"] = r["gain_margin"] * veh.gearing
    data = {k: ("pilot", num(k), {"units": u}) for k, u in units.items()}
    data.update(
        stable=("pilot", np.array([bool(r.get("stable", False)) for r in results]),
                {"units": "1", "long_name": "every closed-loop eigenvalue at nominal gearing "
                                            "has Re < 0 (meaningful where status is ok)"}),
        band_stable=("pilot", np.array([bool(r.get("band_stable", False)) for r in results]),
                     {"units": "1", "long_name": "no closed-loop eigenvalue with Re > 0 in 0.5-30 Hz"}),
        pilot_kp=("pilot", num("kp"), {"units": "1"}), pilot_alpha=("pilot", num("alpha"), {"units": "1"}),
        seconds=("pilot", num("seconds"), {"units": "s"}),
        status=("pilot", np.array([r["status"] for r in results], dtype=str),
                {"units": "1", "long_name": "ok, unreachable (the arm cannot reach the grip) or failed "
                              "(see message)"}),   # text: no CF flags (they need numbers)
        message=("pilot", np.array([r["message"][:300] for r in results], dtype=str), {"units": "1"}))
    ds = xr.Dataset(data, coords={"pilot": ("pilot", sample["pilot"].values, {"units": "1"})})
    for k in SAMPLE_VARS:
        if k in sample:
            ds[k] = sample[k].assign_attrs(units=sample[k].attrs.get("units", "1"))
    ds.attrs.update({k: v for k, v in sample.attrs.items()},
                    vehicle=veh.name, nominal_gearing=veh.gearing, gearing_unit=veh.gearing_unit,
                    sign_convention="L = -P V; closed loop 1 + k L = 0, k = gearing / nominal")
    return ds


def _bar(progress, total):
    if progress is True:
        from tqdm import tqdm
        return tqdm(total=total, desc="pilots", unit="pilot", file=sys.stderr)
    return progress


@recorded("rpc_population")
def rpc_population(sample=20, *, vehicle=None, setting=None, activations=None, base=None,
                   out=None, progress=None, quantiles=QUANTILES) -> xr.Dataset:
    """PAO margins of every pilot of a sampled population at one setting.

    Each pilot's kp and alpha are the setting's times its factors. With `out`, writes
    population_margins.nc (per pilot), .csv, .json (counts, unstable fraction with its
    confidence interval, quantiles, the base pilot's own margins) and .png.

    Parameters
    ----------
    sample : int or xarray.Dataset
        An `analysis.population.sampling.sample_population` dataset, or a number of pilots drawn
        with the default spread (seed 0).
    vehicle : Vehicle, str or Path, optional
        A `vehicle.Vehicle` or a vehicle file (default: the shipped example).
    setting : Setting, optional
        The nominal kp, kv and alpha (default ``Setting()``: kp 0.5, kv 0, alpha 1).
    activations : Activations, optional
        a0: None (default) gives every pilot the base pilot's eq. (59) optimum at the
        nominal setting; "per-pilot" optimises each pilot; else fixed for every pilot
        (see the module docstring). Optimised a0 are kept in the result store of
        `activations.cache`, else of `out`.
    base : BasePilot, optional
        The base pilot and the strength law of the sample (default `BasePilot()`).
    out : str, Path or Outputs, optional
        Folder for the files and the per-pilot result store (`Outputs.plots` off: no
        figure); default none written.
    progress : bool or object, optional
        True for a tqdm bar on stderr, or an object with update(); one step per pilot.
    quantiles : sequence of float
        Quantiles of the margins in the summary.

    Returns
    -------
    xarray.Dataset
        The per-pilot margins and status; ``attrs["summary"]`` holds
        `analysis.loop.distribution.distribution` (JSON) with the base pilot's own
        margins under "nominal".

    Examples
    --------
    >>> from pilotbdft.jobs.activations import Activations
    >>> ds = rpc_population(2, activations=Activations(a0=0.05))
    >>> ds.sizes["pilot"]
    2
    """
    from pilotbdft.analysis.population.sampling import sample_population
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.vehicle import Vehicle, load_vehicle
    from pilotbdft.jobs._base import BasePilot, Outputs, open_store
    from pilotbdft.jobs.activations import Activations
    s = setting or Setting()
    s = Setting(float(s.kp), float(s.kv), float(s.alpha))   # 1 and 1.0: one cache key
    act, base, outputs = activations or Activations(), base or BasePilot(), Outputs.of(out)
    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    if not isinstance(sample, xr.Dataset):
        sample = sample_population(sample, seed=0)
    params = base.load()
    base_doc = (input_data(params), str(params.path))
    cache = act.cache or (None if outputs is None else outputs.folder)
    store = open_store(cache) if cache is not None else None
    spec, a0_policy = _a0_policy(act.a0, params, s, cache)
    stores = (store, cache)
    nominal = _evaluate(None, s, spec, veh, base_doc, stores)
    bar = _bar(progress, sample.sizes["pilot"])
    results = []
    for row in _rows(sample):
        results.append(_evaluate(row, s, spec, veh, base_doc, stores, base.strength_law))
        if bar is not None:
            bar.update(1)
    if progress is True:
        bar.close()
    ds = _dataset(sample, results, veh)
    summary = distribution(ds, quantiles)
    nominal["critical_gearing"] = nominal.get("gain_margin", np.nan) * veh.gearing
    if nominal.get("a0") is not None:   # keyed by muscle, as every per-muscle vector in JSON
        nominal["a0"] = dict(zip((m.label for m in params.enabled_muscles), nominal["a0"]))
    summary.update(setting={"kp": s.kp, "alpha": s.alpha, "kv": s.kv}, a0_policy=a0_policy,
                   strength_law=base.strength_law,
                   nominal=nominal, vehicle={"name": veh.name, "nominal_gearing": veh.gearing,
                                             "gearing_unit": veh.gearing_unit})
    ds.attrs.update(a0_policy=a0_policy, summary=json.dumps(json_ready(summary)))
    if outputs is not None:
        _write(Path(outputs.folder), ds, summary, outputs.plots)
    return ds


def _a0_policy(a0, params, setting, cache):
    """(the a0 spec every pilot is evaluated with, the policy's description)."""
    if a0 is None:   # the base pilot's optimum, shared (see the module docstring)
        from pilotbdft.pilot.assembly import build_pilot_model
        from pilotbdft.jobs.linearize import LOOP_PILOT, pilot_statespace
        a0 = list(pilot_statespace(build_pilot_model(params), setting, None, cache, LOOP_PILOT)[1])
        return a0, "the base pilot's eq. (59) optimum at the nominal setting, for every pilot"
    if isinstance(a0, str) and a0 == "per-pilot":
        return None, "optimised per pilot (eq. 59)"
    return a0, f"fixed: {a0}"


def _with_units(summary: dict) -> dict:
    """`summary` with the unit of every number whose key names none: a units map of the
    counts, fractions, quantile probabilities, the setting and the base pilot's margins, and
    in each margin's distribution (which keeps its ``unit``) a map for its quantiles, min
    and max (so that they do not take the quantile probabilities' unit)."""
    from pilotbdft.io.units import udunits
    from pilotbdft.jobs.rpc import margin_units
    gearing = margin_units(summary["vehicle"]["gearing_unit"])["nominal_gearing"]
    units = {**dict.fromkeys(("n_pilots", "n_evaluated", "ok", "unreachable", "failed", "n",
                              "unstable", "fraction", "ci_low", "ci_high", "confidence",
                              "quantiles", "n_finite", "kp", "alpha", "kv", "a0"), "1"),
             "nominal_gearing": gearing, "critical_gearing": gearing,
             "phase_margin": "degree", "seconds": "s"}
    doc = dict(summary)
    for name in MARGIN_VARIABLES:
        if isinstance(doc.get(name), dict):
            unit = gearing if name == "critical_gearing" else udunits(doc[name]["unit"] or "1")
            units[name] = unit
            doc[name] = {**doc[name], "unit": unit, "units": dict.fromkeys(("quantiles", "min", "max"), unit)}
    return {**doc, "units": units}


def _write(out: Path, ds: xr.Dataset, summary: dict, plots: bool):
    from pilotbdft.io.writers import write
    from pilotbdft.io.files import atomic_path, write_json
    out.mkdir(parents=True, exist_ok=True)
    write(ds, out / "population_margins.nc")
    with atomic_path(out / "population_margins.csv") as tmp:   # columns as margins.csv, plus the pilot
        frame = ds.drop_vars("message").to_dataframe()
        frame.insert(frame.columns.get_loc("critical_gearing") + 1, "gearing_unit", ds.attrs["gearing_unit"])
        frame.to_csv(tmp)
    write_json(out / "population_margins.json", _with_units(summary))   # strict; history, inputs hash
    if plots:
        from pilotbdft.plotting.population_margins import population_margins
        population_margins(ds, out / "population_margins.png")
