"""BDFT envelopes over a population of pilots (the chapter's long-term goal: envelopes for
designers rather than one pilot's curve).

Each virtual pilot scales the default pilot's segment masses and inertias (body mass),
joint stiffness and damping (one factor per joint) and muscle strength f0 by log-normal
factors; geometry is kept (scaling segment lengths would also move the cockpit posture,
which this version does not model). Pilots run in parallel worker processes, each with
its own compiled model; with `optimise=True` each pilot gets its own activations.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import xarray as xr


@dataclass(frozen=True)
class Spread:
    mass_cv: float = 0.15       # body-mass scatter (log-normal sigma), assumption
    stiffness_cv: float = 0.30  # passive joint stiffness/damping scatter, assumption
    strength_cv: float = 0.20   # muscle strength scatter, assumption


def sample_pilots(base, n, seed=0, spread=Spread()):
    """n override dicts for `load_pilot(..., overrides=)`, and the factors drawn."""
    raw = base.input_data()   # any model format, with the base's own overrides
    rng = np.random.default_rng(seed)
    val = lambda node, key: node[key]["value"]
    out = []
    for i in range(n):
        fm = float(np.exp(spread.mass_cv * rng.standard_normal()))
        fj = {j: float(np.exp(spread.stiffness_cv * rng.standard_normal())) for j in base.joints}
        fs = float(np.exp(spread.strength_cv * rng.standard_normal()))
        scaled = lambda node: {"mass": val(node, "mass") * fm,
                               "inertia": [v * fm for v in val(node, "inertia")]}
        ov = {"bodies": {b: scaled(raw["bodies"][b]) for b in ("humerus", "forearm")},
              "hand": scaled(raw["hand"]),
              "joints": {j: {"stiffness": (np.asarray(base.joints[j].stiffness) * f).tolist(),
                             "damping": (np.asarray(base.joints[j].damping) * f).tolist()}
                         for j, f in fj.items()},
              "muscles": {m["label"]: {"heads": {h["mobl_name"]: {"f0": val(h, "f0") * fs}
                                                 for h in m["heads"]}}
                          for m in raw["muscles"]}}
        out.append((ov, {"pilot": i, "mass_factor": fm, "strength_factor": fs,
                         **{f"{j}_stiffness_factor": f for j, f in fj.items()}}))
    return out


def _one_pilot(job):
    from ..pilot.assembly import build_pilot_model
    from ..pilot.params import load_pilot_data
    from .optimize import optimize_activations
    from .sweep import SweepRunner
    (data, path), overrides, factors, setting, freqs, a0 = job
    params = load_pilot_data(data, path, overrides)
    pm = build_pilot_model(params)
    if a0 is None:
        a0 = optimize_activations(pm, "gradient", kp=setting.kp, kv=setting.kv,
                                  alpha=setting.alpha).a0
    ds = SweepRunner(pm).run(setting, freqs, np.asarray(a0, float))
    return factors, ds["gain"].values, ds["phase"].values, ds["converged"].values, list(a0)


def population_bdft(base, n, setting, freqs, a0=None, seed=0, spread=Spread(), workers=None,
                    on_done=None) -> xr.Dataset:
    """BDFT of n sampled pilots; returns gain/phase over (pilot, frequency) plus factors."""
    source = (base.input_data(), str(base.path))
    jobs = [(source, ov, fac, setting, np.asarray(freqs, float), a0)
            for ov, fac in sample_pilots(base, n, seed, spread)]
    workers = workers or min(n, os.cpu_count() or 1)
    results = []
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for res in pool.map(_one_pilot, jobs):
                results.append(res)
                if on_done:
                    on_done(res)
    else:
        for job in jobs:
            results.append(_one_pilot(job))
            if on_done:
                on_done(results[-1])
    f = np.asarray(freqs, float)
    ds = xr.Dataset(
        {"gain": (("pilot", "frequency"), np.array([r[1] for r in results]), {"units": "rad/(m/s^2)"}),
         "phase": (("pilot", "frequency"), np.array([r[2] for r in results]), {"units": "deg"}),
         "converged": (("pilot", "frequency"), np.array([r[3] for r in results])),
         "a0": (("pilot", "muscle"), np.array([r[4] for r in results]))},
        coords={"pilot": np.arange(n), "frequency": ("frequency", f, {"units": "Hz"})})
    for key in results[0][0]:
        if key != "pilot":
            ds[key] = ("pilot", np.array([r[0][key] for r in results]))
    ds.attrs.update(setting=setting.label, seed=seed, mass_cv=spread.mass_cv,
                    stiffness_cv=spread.stiffness_cv, strength_cv=spread.strength_cv)
    return ds


def envelope_plot(ds, path, nominal=None):
    from matplotlib.figure import Figure   # no pyplot, no backend choice
    from matplotlib.ticker import FuncFormatter, NullFormatter
    f = ds["frequency"].values
    g = ds["gain"].values
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.subplots()
    for row in g:
        ax.loglog(f, row, color="0.75", lw=0.8)
    ax.fill_between(f, np.nanmin(g, 0), np.nanmax(g, 0), color="C0", alpha=0.15, label="min-max envelope")
    ax.loglog(f, np.nanmedian(g, 0), "C0", lw=2, label="median")
    if nominal is not None:
        ax.loglog(nominal["frequency"].values, nominal["gain"].values, "k--", label="default pilot")
    ax.set_xticks([t for t in (0.5, 0.8, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20)
                   if f.min() * 0.95 <= t <= f.max() * 1.05])
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("excitation frequency [Hz]")
    ax.set_ylabel("gain [rad/(m/s²)]")
    ax.set_title(f"BDFT envelope over {ds.sizes['pilot']} pilots ({ds.attrs['setting']})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    return fig
