"""User-level jobs: each owns its settings, caching and outputs, writes through the
result store (io.store) and returns xarray data. The CLI and notebooks call these.

Names are imported on first use (the table below), so adding a job is one line here and
importing the package stays cheap.
"""
from __future__ import annotations

from pilotbdft._lazy import lazy_exports

_EXPORTS = {
    "run_bdft": "bdft", "sweep_setting": "bdft", "DEFAULT_SETTINGS": "bdft",
    "run_linear_bdft": "linear_bdft",
    "run_study": "study", "run_reproduce": "reproduce", "run_claims": "claims",
    "cached_activations": "activations", "parse_a0": "activations",
    "JobError": "_base", "open_store": "_base", "output_dir": "_base",
    "Activations": "activations", "Outputs": "_base", "BasePilot": "_base",
    "PILOT_SETTINGS": "_base", "BARE_STICK": "_base", "grid": "study", "Scenario": "simulate",
    "StateSpaceOptions": "linearize", "MarginOptions": "rpc", "DescribingOptions": "rpc_describing",
    "Execution": "population",
    "model_identity": "_base", "check_memory": "_base",
    "run_linearize": "linearize", "pilot_statespace": "linearize", "run_rpc": "rpc", "rpc_map": "rpc",
    "rpc_population": "rpc_population", "rpc_describing": "rpc_describing",
    "population_job": "population", "open_population": "population",
    "run_sensitivity": "sensitivity", "run_fit": "fit", "run_simulation": "simulate",
    "compile_native": "compile",
    "run_tasks": "tasks", "TasksOptions": "tasks",
}

__getattr__, __all__ = lazy_exports(__name__, _EXPORTS)
