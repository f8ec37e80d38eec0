"""Job: the pilot linearised at the operating point of a setting, as a python-control
state-space model, written as `.npz` and MATLAB `.mat` with a JSON summary."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilotbdft._cache import cache_folder
from pilotbdft.io.provenance import recorded

__all__ = ["run_linearize", "pilot_statespace", "StateSpaceOptions", "LOOP_PILOT",
           "linear_check_warned", "LinearCheckWarning", "describing_pilot", "DESCRIBING_FREQS_HZ",
           "LINEARIZE_UNITS"]

# the unit of every number of linearize.json that its key does not name (io.units.key_unit),
# beside the channels' units: the setting, a0, slopes, damping ratios and state counts are
# pure numbers; the per-muscle reflex split's gains are stick angle per lateral specific
# force (analysis.linear.reflex). The reduction's error (bound and measured, max |H - H_r|)
# and Hankel singular values are over channels of several units (assumption: stated as
# "1", as bdft.nc's equilibrium_max_rate); the reflex split's residual is a relative norm.
LINEARIZE_UNITS = {"a0": "1", "kp": "1", "kv": "1", "alpha": "1", "states": "1",
                   "damping_ratio": "1", "full_order": "1", "order": "1", "error_bound": "1",
                   "error_measured": "1", "hankel_singular_values": "1", "clip_slope": "1",
                   "gain_with_reflex": "rad/(m/s^2)", "gain_without_reflex": "rad/(m/s^2)",
                   "split_residual": "1"}


@dataclass(frozen=True)
class StateSpaceOptions:
    """How the linear pilot is cut down: its reduction and its channels.

    Parameters
    ----------
    reduce_to : {None, "minimal", "balanced", "modal"}
        None keeps every generated state; "minimal" drops the neutral redundant
        coordinates; "balanced" keeps `order` states; "modal" the modes below `max_hz`
        (`analysis.linear.statespace.linearize_pilot`).
    order : int, optional
        States kept by balanced truncation.
    max_hz : float, optional
        Highest mode kept by modal reduction, Hz.
    inputs, outputs : list of str, optional
        Channels to keep (default all, `analysis.linear.statespace.pilot_io`).

    Examples
    --------
    >>> StateSpaceOptions(reduce_to="minimal").order is None
    True
    """
    reduce_to: str | None = None
    order: int | None = None
    max_hz: float | None = None
    inputs: tuple | None = None
    outputs: tuple | None = None

    def keywords(self) -> dict:
        """The keywords of `analysis.linear.statespace.linearize_pilot`."""
        return dataclasses.asdict(self)


# the loop's view of the pilot: minimal, lateral and vertical specific force to stick angle
LOOP_PILOT = StateSpaceOptions("minimal", inputs=("accel_lateral", "accel_vertical"),
                               outputs=("stick_angle",))


def pilot_statespace(pm, setting, activations=None, store_dir=None, options=None):
    """(StateSpace, a0, a0 origin) of the pilot at the equilibrium of a `Setting`.

    `activations` (`Activations`, default: optimised by eq. 59) are kept in the result
    store of `activations.cache`, else of `store_dir` (default: ``activations`` in the
    documented cache: `_cache.cache_folder`); `options`: `StateSpaceOptions` (default: every state and channel)."""
    from pilotbdft.analysis.linear.statespace import linearize_pilot
    from pilotbdft.jobs.activations import Activations
    activations = activations or Activations()
    eq = pm.equations()
    values = {"alpha": setting.alpha}
    a0v, origin = None, "none (no muscles)"
    if pm.muscles:
        where = store_dir or cache_folder("activations")
        a0v, res = activations.resolve(pm, where, setting)
        origin = "given" if res is None else f"optimised (eq. 59, J = {res.J:.4g})"
        values.update(kp=setting.kp, kv=setting.kv, a0=a0v)
    kw = (options or StateSpaceOptions()).keywords()
    kw["inputs"], kw["outputs"] = (None if v is None else list(v) for v in (kw["inputs"], kw["outputs"]))
    return linearize_pilot(pm, eq.param_vector(values), **kw), a0v, origin


DESCRIBING_FREQS_HZ = (0.5, 0.8, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)


def describing_pilot(lp, amplitude, freqs=DESCRIBING_FREQS_HZ) -> tuple:
    """The describing-function pilot at a lateral amplitude: the stick's first harmonic per
    unit lateral specific force, from harmonic balance of the nonlinear pilot at each
    frequency, beside the linear pilot's at the same frequencies.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot (its model, operating point and setting).
    amplitude : float
        Lateral specific-force amplitude A, m/s^2.
    freqs : sequence of float
        Frequencies, Hz.

    Returns
    -------
    tuple
        (record: the `linear_check` record at that amplitude, whose ``gain_nonlinear`` and
        ``phase_nonlinear`` are the describing function; control.FrequencyResponseData of
        the describing function, stick angle per lateral specific force, rad/(m/s^2)).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.linear.pilot import linear_pilot
    >>> pm = build_pilot_model(with_pilot=False)
    >>> record, frd = describing_pilot(linear_pilot(pm, pm.equations().param_vector()), 1.0, [2.0])
    >>> record["verdict"], frd.ninputs
    ('agrees', 1)
    """
    import control
    from pilotbdft.analysis.linear.check import linear_check
    freqs = [float(f) for f in freqs]
    record = linear_check(lp, freqs=freqs, amplitude=float(amplitude))
    record["rule"] = record["rule"].replace("linear gain within", "amplitude effect: linear gain within")
    if "gain_nonlinear" not in record:
        return record, None
    N = np.asarray(record["gain_nonlinear"]) * np.exp(1j * np.radians(record["phase_nonlinear"]))
    return record, control.frd(N, 2 * np.pi * np.asarray(freqs), inputs="accel_lateral",
                               outputs="stick_angle")


@recorded("run_linearize")
def run_linearize(params=None, setting=None, *, activations=None, options=None, model=None,
                  out=None, check=True, amplitude=None):
    """The pilot linearised at the static equilibrium of a setting (python-control).

    With `out`, writes `pilot.npz`, `pilot.mat` and `linearize.json` (setting, a0 and its
    origin, the operating point and the kink rule, reduction and its error, modes, and
    with `check` the comparison with harmonic balance at a small amplitude).

    Parameters
    ----------
    params : PilotParams, optional
        The pilot data (default: the bundled pilot).
    setting : Setting, optional
        kp, kv and alpha (default ``Setting()``: kp 0.5, kv 0, alpha 1).
    activations : Activations, optional
        a0: fixed, or optimised by eq. (59) (the default) and kept in the result store of
        `activations.cache`, else of `out`, else of a temporary folder.
    options : StateSpaceOptions, optional
        Reduction and channels (default: every state, input and output).
    model : ModelOptions, optional
        How the pilot is built (default `ModelOptions()`).
    out : str, Path or Outputs, optional
        Folder for the files (default: none written).
    check : bool
        Compare the linear pilot with harmonic balance at a small amplitude (warned about
        when it differs); the record is ``sys.check``.
    amplitude : float, optional
        Also the describing-function pilot at this lateral amplitude, m/s^2
        (`describing_pilot`): ``sys.describing`` (its record, in linearize.json, and
        ``pilot_describing.npz``) and ``sys.describing_frd``.

    Returns
    -------
    control.StateSpace
        Named states, inputs and outputs; ``sys.linear_pilot`` is the `LinearPilot`.

    Examples
    --------
    >>> from pilotbdft.jobs.activations import Activations
    >>> sys = run_linearize(activations=Activations(a0=0.05),
    ...                     options=StateSpaceOptions(reduce_to="minimal"), check=False)
    >>> sys.ninputs > 0 and sys.noutputs > 0
    True
    """
    from pilotbdft.analysis.steady.sweep import Setting
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.jobs._base import Outputs
    setting = setting or Setting()
    out = None if out is None else Path(Outputs.of(out).folder)
    pm = build_pilot_model(params, model)
    sys, a0v, origin = pilot_statespace(pm, setting, activations, out, options)
    lp = sys.linear_pilot
    sys.check = linear_check_warned(lp) if check else {"verdict": "not evaluated: not asked for"}
    sys.describing, sys.describing_frd = (None, None) if amplitude is None else \
        describing_pilot(lp, amplitude)
    if out is not None:
        _write(out, pm, sys, setting, a0v, origin)
    return sys


def _write(out, pm, sys, setting, a0v, origin):
    """pilot.npz, pilot.mat and linearize.json."""
    from pilotbdft.analysis.linear.modal import modes
    from pilotbdft.io.files import write_json
    from pilotbdft.io.units import LINEAR_PILOT_UNITS
    from pilotbdft.vehicle import save_statespace
    lp = sys.linear_pilot
    meta = {"kp": setting.kp, "alpha": setting.alpha, "kv": setting.kv, "a0_origin": origin,
            "a0": None if a0v is None else dict(zip(pm.muscle_labels, map(float, a0v))),
            "conventions": "airframe axes x forward, y up, z right; stick angle positive "
                           "= grip to the right; grip force = force of the forearm on "
                           "hand + stick at the wrist"}
    for suffix in (".npz", ".mat"):
        save_statespace(sys, out / f"pilot{suffix}", meta)
    f, z = modes(np.asarray(sys.A, float))
    from pilotbdft.analysis.linear.check import CHECK_FREQS_HZ
    from pilotbdft.analysis.linear.reflex import reflex_by_muscle
    by_muscle = reflex_by_muscle(lp, CHECK_FREQS_HZ) if lp.pm.muscles else None
    summary = dict(meta, linear_pilot=lp.summary(), check=sys.check, states=sys.nstates,
                   reflex_by_muscle=by_muscle,
                   inputs=list(sys.input_labels), outputs=list(sys.output_labels),
                   units={**getattr(sys, "units", {}), **LINEAR_PILOT_UNITS, **LINEARIZE_UNITS},
                   modes=[{"frequency_hz": float(a), "damping_ratio": float(b)}
                          for a, b in zip(f, z)],
                   reduction=sys.reduction.to_dict() if getattr(sys, "reduction", None) else None,
                   describing_function=sys.describing)
    write_json(out / "linearize.json", summary)
    if sys.describing_frd is not None:
        d = sys.describing
        response = np.asarray(d["gain_nonlinear"]) * np.exp(1j * np.radians(d["phase_nonlinear"]))
        np.savez(out / "pilot_describing.npz", frequency_hz=np.asarray(d["frequencies_hz"]),
                 response=response, amplitude_mps2=d["amplitude_mps2"],
                 units="frequency Hz; response rad/(m/s^2), stick angle per lateral specific force")


def linear_check_warned(lp) -> dict:
    """`analysis.linear.pilot.linear_check` of `lp`, with a warning when it does not agree.

    Parameters
    ----------
    lp : LinearPilot
        The linear pilot.

    Returns
    -------
    dict
        The check record.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.linear.pilot import linear_pilot
    >>> pm = build_pilot_model(with_pilot=False)
    >>> linear_check_warned(linear_pilot(pm, pm.equations().param_vector()))["verdict"]
    'agrees'
    """
    import warnings
    from pilotbdft.analysis.linear.check import check_message, linear_check
    record = linear_check(lp)
    message = check_message(record)
    if message:
        warnings.warn(message, LinearCheckWarning, stacklevel=2)
    return record


class LinearCheckWarning(UserWarning):
    """The linear pilot differs from the nonlinear one at a small amplitude."""
