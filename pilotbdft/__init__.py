"""pilotbdft: biodynamic feedthrough of a helicopter pilot from a multibond-graph arm model.

The Python API reads like the command line; every name is imported on first use, so
`import pilotbdft` stays cheap::

    import pilotbdft as pb
    params = pb.load_pilot()                    # or a .toml / .json / .osim model file
    pm = pb.build(params, muscles=True)         # the arm + stick bond graph (ModelOptions)
    ds = pb.bdft("results", pb.parse_freqs("0.8:8:20"))   # the main job -> xarray.Dataset
    sys = pb.linearize(params, kp=0.5, alpha=1.0)          # control.StateSpace

Jobs: `bdft`, `study`, `reproduce`, `claims`, `fit`, `population`, `sensitivity`,
`linearize`, `rpc`, `rpc_map`, `rpc_population`, `simulate` (time histories); `optimize` finds the activations of
eq. (59) for a built model. The engine's own `simulate` is `pilotbdft.bondgraph.simulate`.
"""
from ._lazy import lazy_exports

__version__ = "0.2.0"

_API = {
    "load_pilot": ("pilotbdft.io", "load_model"),
    "build": ("pilotbdft.pilot.assembly", "build_pilot_model"),
    "ModelOptions": ("pilotbdft.pilot.assembly", "ModelOptions"),
    "parse_freqs": ("pilotbdft.analysis.bdft", "parse_freqs"),
    "bdft": ("pilotbdft.jobs.bdft", "run_bdft"),
    "study": ("pilotbdft.jobs.study", "run_study"),
    "reproduce": ("pilotbdft.jobs.reproduce", "run_reproduce"),
    "claims": ("pilotbdft.jobs.claims", "run_claims"),
    "fit": ("pilotbdft.jobs.fit", "run_fit"),
    "population": ("pilotbdft.jobs.population", "population_job"),
    "sensitivity": ("pilotbdft.jobs.sensitivity", "run_sensitivity"),
    "linearize": ("pilotbdft.jobs.linearize", "run_linearize"),
    "rpc": ("pilotbdft.jobs.rpc", "run_rpc"),
    "rpc_map": ("pilotbdft.jobs.rpc", "rpc_map"),
    "rpc_population": ("pilotbdft.jobs.rpc_population", "rpc_population"),
    "optimize": ("pilotbdft.analysis.optimize", "optimize_activations"),
    "simulate": ("pilotbdft.jobs.simulate", "run_simulation"),
}

__getattr__, _names = lazy_exports(__name__, _API)
__all__ = ["__version__", *_names]


def __dir__():
    return sorted(set(globals()) | set(_API))
