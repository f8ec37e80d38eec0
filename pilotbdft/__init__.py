"""pilotbdft: biodynamic feedthrough of a helicopter pilot from a multibond-graph arm model.

The Python API reads like the command line; every name is imported on first use, so
`import pilotbdft` stays cheap::

    import pilotbdft as pb
    params = pb.load_pilot()                    # or a .toml / .json / .osim model file
    pm = pb.build(params, muscles=True)         # the arm + stick bond graph (ModelOptions)
    ds = pb.bdft("results", pb.parse_freqs("0.8:8:20"))   # the main job -> xarray.Dataset
    sys = pb.linearize(params, pb.Setting(kp=0.5, alpha=1.0))   # control.StateSpace

`pilotbdft.__all__` is the public API: the jobs (`bdft`, `linear_bdft`, `study`,
`reproduce`, `claims`, `fit`, `population`, `sensitivity`, `linearize`, `rpc`, `rpc_map`,
`rpc_population`, `rpc_describing`, `simulate`, `compile_native`), the pilot and vehicle
models with their options, the sweeps' settings, the activations of eq. (59) (`optimize`),
the linear pilot with its check, and the pilot-vehicle loop's margins. Each is documented
with its parameters and an example; every other module is internal and may change.
"""
from pilotbdft._lazy import lazy_exports

__version__ = "0.2.0"

_API = {
    # jobs: each owns its settings, caching and outputs and returns xarray data
    "bdft": ("pilotbdft.jobs.bdft", "run_bdft"),
    "linear_bdft": ("pilotbdft.jobs.linear_bdft", "run_linear_bdft"),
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
    "rpc_describing": ("pilotbdft.jobs.rpc_describing", "rpc_describing"),
    "simulate": ("pilotbdft.jobs.simulate", "run_simulation"),
    "compile_native": ("pilotbdft.jobs.compile", "compile_native"),
    # the pilot, the vehicle and their options
    "load_pilot": ("pilotbdft.io", "load_model"),
    "build": ("pilotbdft.pilot.assembly", "build_pilot_model"),
    "ModelOptions": ("pilotbdft.pilot.assembly", "ModelOptions"),
    "PilotModel": ("pilotbdft.pilot.assembly", "PilotModel"),
    "load_vehicle": ("pilotbdft.vehicle", "load_vehicle"),
    "Vehicle": ("pilotbdft.vehicle", "Vehicle"),
    # settings, sweeps and activations
    "Setting": ("pilotbdft.analysis.steady.sweep", "Setting"),
    "SweepOptions": ("pilotbdft.analysis.steady.sweep", "SweepOptions"),
    "Activations": ("pilotbdft.jobs.activations", "Activations"),
    "Outputs": ("pilotbdft.jobs._base", "Outputs"),
    "OptimizeOptions": ("pilotbdft.analysis.activations.options", "OptimizeOptions"),
    "SweepRunner": ("pilotbdft.analysis.steady.sweep", "SweepRunner"),
    "parse_freqs": ("pilotbdft.analysis.steady.marching", "parse_freqs"),
    "optimize": ("pilotbdft.analysis.activations.optimize", "optimize_activations"),
    # the linear pilot and the pilot-vehicle loop
    "linear_pilot": ("pilotbdft.analysis.linear.pilot", "linear_pilot"),
    "LinearPilot": ("pilotbdft.analysis.linear.pilot", "LinearPilot"),
    "UnstableEquilibrium": ("pilotbdft.analysis.linear.pilot", "UnstableEquilibrium"),
    "linear_check": ("pilotbdft.analysis.linear.pilot", "linear_check"),
    "linearize_pilot": ("pilotbdft.analysis.linear.statespace", "linearize_pilot"),
    "operating_point": ("pilotbdft.analysis.operating", "operating_point"),
    "OperatingPoint": ("pilotbdft.analysis.operating", "OperatingPoint"),
    "loop_transfer": ("pilotbdft.analysis.loop.margins", "loop_transfer"),
    "margins": ("pilotbdft.analysis.loop.margins", "margins"),
    "Margins": ("pilotbdft.analysis.loop.margins", "Margins"),
    # files
    "write": ("pilotbdft.io.writers", "write"),
}

__getattr__, _names = lazy_exports(__name__, _API)
__all__ = ["__version__", *_names]


def __dir__():
    return sorted(set(globals()) | set(_API))
