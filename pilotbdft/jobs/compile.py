"""The native code of the main job's models, compiled ahead of time at -O1 into the cache.

`pilotbdft bdft` compiles what it needs when it first needs it, the two large libraries
(the full model's Jacobian, for harmonic balance's Floquet and coupled steps, and the
optimiser's CVODES adjoint library) at -O0, which builds 2.3-3.2x faster (`analysis.native`).
This job builds every library of those models at -O1 (each library's functions as C files
compiled at the same time), which later runs load instead: -O0 costs the optimiser ~1.6x
its CPU (`benchmarks/native_levels.py --runtime`; benchmarks/README.md).
"""
from __future__ import annotations

__all__ = ["compile_native"]


def compile_native(params=None, muscles=True, bare=True, method="gradient"):
    """Compile the native code the main job (`run_bdft`) uses for a model into the cache.

    Parameters
    ----------
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    muscles : bool
        The model with its muscles (the main job's), or the passive arm.
    bare : bool
        Also the bare stick's functions (the main job sweeps it beside the pilot).
    method : str
        The activation optimiser the job will use; "gradient" needs the adjoint library.

    Returns
    -------
    list of pathlib.Path
        The shared libraries of the models' functions (compiled now or found in
        `analysis.native.cache_dir()`) that this process had not loaded before; empty
        without a C compiler or with PILOTBDFT_NATIVE=0.

    Examples
    --------
    About a minute and 0.7 GB of compiler memory on an empty cache, so not run here:

    >>> from pilotbdft.jobs.compile import compile_native
    >>> libs = compile_native()     # doctest: +SKIP
    """
    from pilotbdft.analysis import native
    from pilotbdft.analysis.activations.optimize import prepare
    from pilotbdft.analysis.steady.sweep import SweepOptions, SweepRunner
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.pilot.params import load_pilot
    params = params if params is not None else load_pilot()
    before = set(native.libraries())
    with native.compiling():
        pm = build_pilot_model(params, muscles=muscles)
        models = [pm] + ([build_pilot_model(params, with_pilot=False)] if bare else [])
        for m in models:
            SweepRunner(m, SweepOptions(solver="periodic")).warm_up()   # the rates and the Jacobian
        if pm.muscles and method == "gradient":
            prepare(pm, method=method)                     # the adjoint library
    return sorted(set(native.libraries()) - before)
