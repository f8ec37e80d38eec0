"""Numerical analyses of a generated pilot model, one sub-package per concept that spans
several modules:

* `steady`: periodic steady states (harmonic balance, time marching) and the sweeps;
* `linear`: the linear pilot (the kink rule at the static equilibrium), its modal split and
  its state-space model;
* `loop`: the pilot-vehicle loop (margins, the coupled simulation, describing functions);
* `activations`: the activations of eq. (59) (cost, graph, optimisers);
* `identification`: measured BDFT and the fit of (kp, alpha);
* `population`: sampled pilots and their BDFT envelopes.

Single modules: the operating point and equilibria (`operating`, `equilibrium`), trend
metrics and the chapter's claims (`metrics`, `claims`, `report`), sensitivities
(`sensitivity`), compiled and native code (`compiled`, `native`, `buffered`) and interrupts and solver errors (`interrupt`, `solver_errors`).

The names below are imported on first use, so `import pilotbdft.analysis` stays cheap.
"""
from __future__ import annotations

from pilotbdft._lazy import lazy_exports

_EXPORTS = {
    "parse_freqs": "steady.marching", "fit_harmonic": "steady.marching", "spectrum": "steady.marching", "steady_states": "steady.marching",
    "Setting": "steady.sweep", "SweepRunner": "steady.sweep",
    "periodic_steady_states": "steady.solve",
    "operating_point": "operating", "reflex_params": "operating",
    "linearize": "linear.modal", "modes": "linear.modal", "linear_bdft": "linear.modal",
    "linearize_pilot": "linear.statespace",
    "optimize_activations": "activations.optimize", "CostFunction": "activations.optimize",
    "trend_metrics": "metrics", "linear_metrics": "metrics",
    "response_sensitivity": "sensitivity", "identify": "identification.fit",
    "sample_population": "population.sampling",
    "margins": "loop.margins", "loop_transfer": "loop.margins",
}

__getattr__, __all__ = lazy_exports(__name__, _EXPORTS)
