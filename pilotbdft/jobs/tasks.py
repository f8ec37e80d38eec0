"""Tasks set the nervous system: the position, force and relax tasks' reflex gains and
co-contraction chosen by their costs on the linear pilot (`analysis.tasks`), each optimum
checked by harmonic balance, the effort weight moved 10x either way, and the verdicts
against the experiments' qualitative findings by rules stated before the run.

Writes tasks.json, tasks.nc (CF-1.8) and tasks.png in the output folder.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.io.provenance import recorded
from pilotbdft.io.units import LINEAR_PILOT_UNITS
from pilotbdft.analysis.tasks.cost import CostOptions
from pilotbdft.analysis.tasks.optimize import TASKS, TaskOptions
from pilotbdft.jobs._base import no_progress, output_dir

__all__ = ["TasksOptions", "run_tasks", "TASK_LABELS"]

TASK_LABELS = {"position": "PT (position)", "force": "FT (force)", "relax": "RT (relax)"}


@dataclass(frozen=True)
class TasksOptions:
    """What `run_tasks` computes.

    Parameters
    ----------
    model : ModelOptions or None
        How the pilot is built. None: `ModelOptions()` with the sourced short-latency
        reflex delay (`pilot.params.reflex_latency`, 25 ms); the linear pilot takes its
        Padé form (`ModelOptions.reflex_delay_pade` order), harmonic balance the exact delay.
    cost : CostOptions
        Effort weight, disturbance and alpha.
    search : TaskOptions
        Bounds, co-contraction grid and tolerances of the search.
    weight_factors : tuple of float
        The effort weight is also run at these multiples (the outcome's sensitivity to w).
    freqs_hz : tuple
        (first, last, count) of the log-spaced grid of the BDFT and admittance curves (Hz).
    check : bool
        Check each optimum by harmonic balance.
    population : int
        Sampled pilots for the BDFT envelopes and PAO margins per task (0: none).
    population_nominal : bool
        Hold every sampled pilot at the nominal pilot's task parameters (the former
        method) instead of re-optimising each task for each pilot (default).
    seed : int
        Seed of the sampled pilots.

    Examples
    --------
    >>> TasksOptions().weight_factors
    (0.1, 10.0)
    """
    model: object = None
    cost: CostOptions = field(default_factory=CostOptions)
    search: TaskOptions = field(default_factory=TaskOptions)
    weight_factors: tuple = (0.1, 10.0)
    freqs_hz: tuple = (0.1, 20.0, 121)
    check: bool = True
    population: int = 0
    population_nominal: bool = False
    seed: int = 0

    def grid(self) -> np.ndarray:
        """The curves' frequencies (Hz).

        Returns
        -------
        ndarray
            Log-spaced frequencies.

        Examples
        --------
        >>> TasksOptions(freqs_hz=(1.0, 10.0, 3)).grid().tolist()
        [1.0, 3.1622776601683795, 10.0]
        """
        lo, hi, n = self.freqs_hz
        return np.geomspace(float(lo), float(hi), int(n))


def _model_options(model):
    """The model's options: those given, or the default pilot with the sourced latency."""
    from pilotbdft.pilot.assembly import ModelOptions
    from pilotbdft.pilot.params import reflex_latency
    return model if model is not None else ModelOptions(reflex_delay=reflex_latency())


def _model_summary(pm) -> dict:
    o = pm.options
    tau = float(o.reflex_delay)
    return {"reflex_delay_s": tau,
            "reflex_delay_source": ("pilotbdft/pilot/data/reflex.toml (short_latency)"
                                    if tau > 0 else "none: eq. (57) without delay"),
            "linear_pilot": (f"Pade form of order {o.reflex_delay_pade}" if tau > 0
                             else "no delay"),
            "harmonic_balance": "exact delay" if tau > 0 else "no delay",
            "options": {k: v for k, v in asdict(o).items() if isinstance(v, (bool, int, float, str))}}


def _task_record(tp, res, f, curves, check):
    t = res["terms"]
    rec = {"parameters": res["parameters"], "cost": res["cost"],
           "stick_angle_variance_rad2": t["stick_angle_variance_rad2"],
           "grip_force_variance_N2": t["grip_force_variance_N2"],
           "cost_terms": {k: v for k, v in t.items()
                          if k not in ("stick_angle_variance_rad2", "grip_force_variance_N2")},
           "stationarity": res["stationarity"], "grid": res["grid"],
           "frequencies_hz": f.tolist(),
           "bdft": {"gain_rad_per_mps2": np.abs(curves["bdft"]).tolist(),
                    "phase_deg": np.degrees(np.angle(curves["bdft"])).tolist()},
           "admittance": {"gain_rad_per_N": np.abs(curves["admittance"]).tolist(),
                          "phase_deg": np.degrees(np.angle(curves["admittance"])).tolist()}}
    if check is not None:
        rec["harmonic_balance_check"] = check
    return rec


def _run_weight(pilots, o, weight, f, bar):
    from pilotbdft.analysis.tasks.optimize import optimize_task
    results, curves = {}, {}
    for task in TASKS:
        results[task] = optimize_task(pilots, task, o.search, weight=weight)
        p = results[task]["parameters"]
        curves[task] = pilots[p["alpha"]].curves(p["theta"], f)
        bar.update(1)
    return results, curves


@recorded("run_tasks")
def run_tasks(out, options: TasksOptions | None = None, progress=no_progress) -> dict:
    """The three tasks' parameters, cost terms, BDFT and admittance, and the verdicts.

    Parameters
    ----------
    out : str or Path
        The output folder (tasks.json, tasks.nc, tasks.png).
    options : TasksOptions, optional
        Model, cost, search, weight factors, curve grid, check.
    progress : callable
        Progress-bar factory ``progress(total, desc, unit)`` (default: none).

    Returns
    -------
    dict
        The content of tasks.json.

    Examples
    --------
    >>> import tempfile
    >>> o = TasksOptions(search=TaskOptions(c_grid=(0.005,), maxiter=3), weight_factors=(),
    ...                  freqs_hz=(0.5, 5.0, 9), check=False)
    >>> doc = run_tasks(tempfile.mkdtemp(), o)
    >>> sorted(doc["tasks"]), len(doc["verdicts"])
    (['force', 'position', 'relax'], 3)
    """
    from pilotbdft.analysis.tasks.check import harmonic_balance_check
    from pilotbdft.analysis.tasks.groups import load_groups, task_pilots
    from pilotbdft.analysis.tasks.verdicts import verdicts
    from pilotbdft.io.files import json_ready, muscle_keyed, write_json
    from pilotbdft.pilot.assembly import build_pilot_model
    o = TasksOptions() if options is None else options
    if o.population and o.search.gain_groups:
        raise ValueError("tasks: --population takes the global gains only (the PAO margins "
                         "need the model's own linearisation, which has one (kp, kv))")
    folder = output_dir(out)
    f = o.grid()
    steps = len(TASKS) * (1 + len(o.weight_factors)) + (len(TASKS) if o.check else 0)
    with progress(steps, "tasks", "step") as bar:
        pm = build_pilot_model(options=_model_options(o.model))
        delayed = pm.options.reflex_delay > 0
        pilots = task_pilots(pm.pade() if delayed else pm, o.cost, o.search)
        tp = pilots[min(pilots, key=lambda a: abs(a - o.cost.alpha))]
        results, curves = _run_weight(pilots, o, o.cost.weight, f, bar)
        checks = {}
        if o.check:
            from pilotbdft.analysis.steady.sweep import SweepRunner
            runner = SweepRunner(pm)
            for task in TASKS:
                p = results[task]["parameters"]
                checks[task] = harmonic_balance_check(pilots[p["alpha"]], p["theta"], runner=runner)
                bar.update(1)
        sensitivity = []
        for factor in o.weight_factors:
            w = o.cost.weight * float(factor)
            res_w, curves_w = _run_weight(pilots, o, w, f, bar)
            sensitivity.append({
                "weight_factor": float(factor), "effort_weight": w,
                "parameters": {t: res_w[t]["parameters"] for t in TASKS},
                "stick_angle_variance_rad2": {t: res_w[t]["terms"]["stick_angle_variance_rad2"] for t in TASKS},
                "grip_force_variance_N2": {t: res_w[t]["terms"]["grip_force_variance_N2"] for t in TASKS},
                "verdicts": [v["verdict"] for v in verdicts(f, curves_w)]})
    doc = {"tasks": {t: _task_record(tp, results[t], f, curves[t], checks.get(t)) for t in TASKS},
           "verdicts": verdicts(f, curves),
           "effort_weight_sensitivity": sensitivity,
           "setup": {"model": _model_summary(pm), "effort_weight": o.cost.weight,
                     "effort": "E[sum_i a_i^2] = sum_i a0_i^2 (static) + sum_i Var(a_i) "
                               "(dynamic, linear pilot); dimensionless",
                     "cost": {"position": "E[stick^2]/E_ref[stick^2] + w E[sum a^2]/E_ref[sum a^2]",
                              "force": "E[F_grip^2]/E_ref[F_grip^2] + w E[sum a^2]/E_ref[sum a^2]",
                              "relax": "E[sum a^2]/E_ref[sum a^2]",
                              "reference": "kp = kv = 0, c = the tonic floor (its posture solution)"},
                     "reference_terms": tp.reference,
                     "gain_groups": (load_groups().to_dict() if o.search.gain_groups
                                     else "none: one global (kp, kv) for all 16 muscles"),
                     "disturbance": o.cost.disturbance.to_dict(), "search": o.search.to_dict(),
                     "meaning": {"kp, kv": "per-group gains: the mean over the 16 muscles",
                                 "c": "activation floor", "theta": "the searched parameters",
                                 "gradient": "d cost / d z, z = (kp/10, kv/2)",
                                 "cost, effort": "relative to the reference pilot's"}},
           "units": TASKS_UNITS}
    if o.population:
        doc["population"] = _population(o, pm.options, results, f, progress)
    # a0 keyed by muscle label in the file (the figure and tasks.nc read the lists)
    write_json(folder / "tasks.json",
               muscle_keyed(json_ready(doc), [m.label for m in pm.params.enabled_muscles]))
    _write_netcdf(folder / "tasks.nc", doc, f)
    from pilotbdft.io.files import atomic_path
    from pilotbdft.plotting.tasks import tasks_figure
    with atomic_path(folder / "tasks.png") as tmp:
        tasks_figure(doc).savefig(tmp, format="png", dpi=120)
    return doc


# the unit of every number of tasks.json that its key does not name (io.units.key_unit)
TASKS_UNITS = {**{k: "1" for k in (
    "kp", "kv", "alpha", "c", "a0", "theta", "gains", "cost", "cost_at_nominal_parameters",
    "effort", "effort_static", "effort_dynamic", "effort_weight", "weight_factor",
    "evaluations", "gradient", "gain_margin", "band_gain_margin", "pilot", "pilots", "seed", "butterworth_order",
    "reflex_delay_pade", "kp_max", "kv_max", "c_grid", "fd_step", "gtol", "maxiter", "start",
    "grid_points_in_band")},
    **LINEAR_PILOT_UNITS, "reflex_delay": "s",
    "stick_angle_variance_rad2": "rad^2", "grip_force_variance_N2": "N^2"}


def _population(o, model_options, results, f, progress) -> dict:
    """Envelopes and margins over sampled pilots, each task re-optimised per pilot (or,
    with `population_nominal`, held at the nominal pilot's parameters)."""
    from pilotbdft.analysis.linear.pilot import UnstableEquilibrium
    from pilotbdft.analysis.population.sampling import build_pilot, sample_population
    from pilotbdft.analysis.tasks.groups import task_pilots
    from pilotbdft.analysis.tasks.optimize import optimize_task
    from pilotbdft.analysis.tasks.population import design_margin, envelope_of, pilot_task_curves
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.vehicle import load_vehicle
    veh, sample = load_vehicle(), sample_population(int(o.population), seed=int(o.seed))
    per = {t: {"gains": [], "margins": [], "pilots": [], "parameters": []} for t in TASKS}
    failed, pilots = [], []
    desc = "tasks population (" + ("nominal parameters" if o.population_nominal
                                   else "re-optimising each task") + ")"
    with progress(int(o.population) * len(TASKS), desc, "task") as bar:
        for i in range(int(o.population)):
            row = {k: sample[k].values[i] for k in sample.data_vars if sample[k].dims == ("pilot",)}
            pilots.append({"pilot": i, "sex": str(row["sex"]), "stature_m": float(row["stature"]),
                           "mass_kg": float(row["mass"])})
            pm = build_pilot_model(build_pilot(row), options=model_options)
            tps = task_pilots(pm.pade() if model_options.reflex_delay > 0 else pm, o.cost,
                              o.search)
            for t in TASKS:
                try:
                    p, rec = _pilot_task(tps, t, results[t], o, optimize_task)
                    rec.update(pilot_task_curves(tps[p["alpha"]], p["theta"], f, veh))
                except UnstableEquilibrium as exc:
                    failed.append({"pilot": i, "task": t, "reason": str(exc)})
                    bar.update(1)
                    continue
                per[t]["gains"].append(rec.pop("bdft_gain"))
                per[t]["margins"].append(rec["gain_margin"])
                per[t]["pilots"].append(i)
                per[t]["parameters"].append({"pilot": i, **rec})
                bar.update(1)
    margins = {t: v["margins"] for t, v in per.items() if v["margins"]}
    dm = design_margin(margins) if margins else {}
    if dm:   # pilot indices of the sample, not of the list of those that ran
        for t, m in dm["per_task"].items():
            m["pilot"] = per[t]["pilots"][m["pilot"]]
        dm["pilot"] = dm["per_task"][dm["task"]]["pilot"]
    return {"pilots": int(o.population), "seed": int(o.seed), "sample": pilots,
            "assumption": ("each sampled pilot holds the nominal pilot's task parameters "
                           "(kp, kv, c, alpha; its own posture solution at c); not re-optimised"
                           if o.population_nominal else
                           "each task re-optimised for each sampled pilot (same cost, weight, "
                           "bounds and grids; each pilot's costs divided by its own reference "
                           "pilot's), started from the nominal optimum"),
            "vehicle": veh.name, "frequencies_hz": f.tolist(),
            "envelope_bdft_gain_rad_per_mps2": {t: envelope_of(v["gains"]) for t, v in per.items()
                                                if v["gains"]},
            "gain_margins": {t: {"pilot": v["pilots"], "gain_margin": v["margins"]}
                             for t, v in per.items()},
            "parameters": {t: v["parameters"] for t, v in per.items()},
            "design_margin": dm, "failed": failed}


def _pilot_task(tps, task, nominal, o, optimize_task):
    """One sampled pilot's parameters in one task: the nominal ones, or re-optimised from
    them (from no reflex where they are unstable for this pilot: an unstable start costs
    `UNSTABLE_COST` with a zero gradient, where the search would stop). Returns
    (parameters, record of the parameters, cost and stationarity)."""
    p = nominal["parameters"]
    if o.population_nominal:
        tp = tps[p["alpha"]]
        return p, {"kp": p["kp"], "kv": p["kv"], "c": p["c"], "alpha": p["alpha"],
                   "cost": tp.cost(task, p["theta"]), "reoptimised": False}
    from pilotbdft.analysis.linear.pilot import UnstableEquilibrium
    try:   # what re-optimising buys: the nominal parameters' cost for this pilot
        at_nominal = tps[p["alpha"]].cost(task, p["theta"])
    except UnstableEquilibrium:
        at_nominal = None   # unstable at the nominal parameters
    s = o.search   # from the nominal optimum; from no reflex if that is unstable here
    start = ((0.0, 0.0) if at_nominal is None
             else (min(p["kp"] / s.kp_max, 1.0), min(p["kv"] / s.kv_max, 1.0)))
    res = optimize_task(tps, task, replace(s, start=start), weight=o.cost.weight)
    q = res["parameters"]
    gains = [v for k, v in res["stationarity"].items() if isinstance(v, dict) and "gradient" in v]
    return q, {"kp": q["kp"], "kv": q["kv"], "c": q["c"], "alpha": q["alpha"],
               "cost": res["cost"], "cost_at_nominal_parameters": at_nominal, "reoptimised": True,
               "stationary": bool(all(g["holds"] for g in gains))}


def _write_netcdf(path: Path, doc, f):
    from pilotbdft.io.netcdf import provenance, write_netcdf
    tasks = [doc["tasks"][t] for t in TASKS]
    var = lambda key, sub: np.array([t[key][sub] for t in tasks])
    dims = ("task", "frequency")
    ds = xr.Dataset(
        {"bdft_gain": (dims, var("bdft", "gain_rad_per_mps2"),
                       {"units": "rad/(m/s^2)", "long_name": "BDFT gain: stick angle / lateral "
                                                            "platform acceleration (linear pilot)"}),
         "bdft_phase": (dims, var("bdft", "phase_deg"),
                        {"units": "degree", "long_name": "BDFT phase"}),
         "admittance_gain": (dims, var("admittance", "gain_rad_per_N"),
                             {"units": "rad/N", "long_name": "admittance gain: stick angle / "
                                                            "lateral grip force (linear pilot)"}),
         "admittance_phase": (dims, var("admittance", "phase_deg"),
                              {"units": "degree", "long_name": "admittance phase"}),
         "kp": ("task", [t["parameters"]["kp"] for t in tasks],
                {"units": "1", "long_name": "reflex gain on muscle stretch chosen by the task"}),
         "kv": ("task", [t["parameters"]["kv"] for t in tasks],
                {"units": "1", "long_name": "reflex gain on lengthening speed chosen by the task"}),
         "alpha": ("task", [t["parameters"]["alpha"] for t in tasks],
                   {"units": "1", "long_name": "factor on the passive stiffness and damping of "
                                               "the shoulder and wrist chosen by the task"}),
         "cocontraction": ("task", [t["parameters"]["c"] for t in tasks],
                           {"units": "1", "long_name": "lower bound of every muscle activation"}),
         "stick_angle_variance": ("task", [t["stick_angle_variance_rad2"] for t in tasks],
                                  {"units": "rad^2", "long_name": "stick angle variance under "
                                                                  "the stated disturbance"}),
         "grip_force_variance": ("task", [t["grip_force_variance_N2"] for t in tasks],
                                 {"units": "N^2", "long_name": "lateral grip force variance "
                                                               "under the stated disturbance"}),
         "task_name": ("task", np.array(list(TASKS), dtype=object),
                       {"units": "1", "long_name": "task: position (PT), force (FT), relax (RT)"})},
        coords={"task": ("task", np.arange(len(TASKS), dtype=np.int32),
                         {"units": "1", "long_name": "task index (0 PT, 1 FT, 2 RT)"}),
                "frequency": ("frequency", np.asarray(f, float),
                              {"units": "Hz", "long_name": "frequency"})})
    attrs = provenance(inputs=doc["setup"], title="pilotbdft tasks: task-chosen reflex gains "
                       "and co-contraction, BDFT and admittance",
                       verdicts="; ".join(f"{v['claim']}: {v['verdict']}" for v in doc["verdicts"]))
    write_netcdf(ds, path, attrs)
