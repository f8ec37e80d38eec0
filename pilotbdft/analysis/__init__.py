"""Numerical analyses of a generated pilot model, one concept per module:

steady states and sweeps (`bdft`, `sweep`, `compiled`, `periodic`), the operating point and
equilibria (`operating`, `equilibrium`), linearisation, modes and state space (`linear`,
`statespace`), activations from eq. (59) (`optimize`), trend metrics and the chapter's
claims (`metrics`, `claims`, `report`), sensitivities and identification (`sensitivity`,
`identify`, `study`), populations (`sampling`, `population`), the pilot-vehicle loop (`rpc`,
`coupled`, `describing`), excitation axes (`excitation`) and interrupts (`interrupt`).

The names below are imported on first use, so `import pilotbdft.analysis` stays cheap.
"""
from __future__ import annotations

from .._lazy import lazy_exports

_EXPORTS = {
    "parse_freqs": "bdft", "fit_harmonic": "bdft", "spectrum": "bdft", "steady_states": "bdft",
    "Setting": "sweep", "SweepRunner": "sweep",
    "periodic_steady_states": "periodic",
    "operating_point": "operating", "reflex_params": "operating",
    "linearize": "linear", "modes": "linear", "linear_bdft": "linear",
    "linearize_pilot": "statespace",
    "optimize_activations": "optimize", "CostFunction": "optimize",
    "trend_metrics": "metrics", "linear_metrics": "metrics",
    "response_sensitivity": "sensitivity", "identify": "identify",
    "sample_population": "sampling",
    "margins": "rpc", "loop_transfer": "rpc",
    "Axis": "excitation", "register_axis": "excitation", "get_axis": "excitation",
}

__getattr__, __all__ = lazy_exports(__name__, _EXPORTS)
