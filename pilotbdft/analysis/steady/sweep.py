"""BDFT of a setting (kp, kv, alpha, amplitude, model): equilibrium, then the sweep.

The sweep writes nothing itself: every finished frequency (its fit row and its spectrum
together, one *unit*) is handed to `on_unit`, and units already known are passed in as
`done`; the job layer commits units to the result store and reads them back. A setting
whose frequencies are all known is not simulated at all.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from pilotbdft.analysis.equilibrium import settle
from pilotbdft.analysis.steady.marching import (SteadyStateProblem, SweepIO, fit_harmonic,
                                                spectrum, steady_states)
from pilotbdft.analysis.compiled import cycle_integrator
from pilotbdft.vehicle.excitation import get_axis
from pilotbdft.analysis import interrupt
from pilotbdft.analysis.operating import reflex_point
from pilotbdft.io.netcdf import index_variable, variable

__all__ = ["Setting", "SweepOptions", "SweepIO", "SweepRunner", "to_dataset", "trend_numbers", "freq_key", "unique_freqs",
           "BDFT_COLUMNS", "SOLVERS", "sweep_memory_bytes"]

SOLVERS = ("marching", "periodic")
SETTLE_TOL = 1e-6   # largest state rate of an equilibrium (the default of `settle`)

BDFT_COLUMNS = ["setting", "model", "kp", "kv", "alpha", "amplitude_mps2", "frequency_hz",
                "gain_rad_per_mps2", "phase_deg", "residual_rms_rad", "outside_power_share",
                "cycles_used", "converged", "hb_residual", "harmonics", "floquet_max",
                "hb_pin_exact", "hb_oversample"]


def freq_key(f) -> float:
    """The frequency as units are keyed and deduplicated (Hz, 9 decimals)."""
    return round(float(f), 9)


def unique_freqs(freqs) -> np.ndarray:
    """Frequencies rounded as freq_key, sorted, each once."""
    return np.unique([freq_key(f) for f in np.unique(np.asarray(freqs, float))])


@dataclass(frozen=True)
class Setting:
    """One neuromuscular setting and the excitation amplitude.

    Parameters
    ----------
    kp, kv : float
        Reflex gains on the muscle stretch and lengthening speed (eq. 57).
    alpha : float
        Factor on the passive stiffness and damping of the alpha joints.
    amplitude : float
        Lateral acceleration amplitude (m/s^2).
    pilot : bool
        Whether the pilot holds the stick (False: the bare stick).

    Examples
    --------
    >>> Setting(kp=1.25, alpha=5.0).label
    'kp=1.25, alpha=5'
    """
    kp: float = 0.5
    kv: float = 0.0
    alpha: float = 1.0
    amplitude: float = 1.0
    pilot: bool = True

    @property
    def label(self) -> str:
        """Human-readable name of the setting."""
        if not self.pilot:
            return "bare stick"
        return f"kp={self.kp:g}, alpha={self.alpha:g}" + (f", kv={self.kv:g}" if self.kv else "")

    def check(self):
        """Raise ValueError for a setting outside the model's domain."""
        for name in ("kp", "kv", "alpha", "amplitude"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
        if self.amplitude <= 0:
            raise ValueError(f"amplitude must be > 0 m/s^2, got {self.amplitude}")
        if self.alpha <= 0:
            raise ValueError(f"alpha must be > 0, got {self.alpha}")


def sweep_memory_bytes(nx, n_freqs, batch, points_per_cycle=64, cycles=4) -> int:
    """Estimated peak memory of a sweep: each frequency in a batch holds its chunk of
    states (nx x points) in the result and about as much in CasADi's map workspace; each
    finished frequency keeps its spectrum and row."""
    chunk = nx * points_per_cycle * cycles * 8
    kept = (points_per_cycle * cycles // 2 + 1 + 16) * 8 + 2000   # spectrum + row + dict
    return int(min(n_freqs, batch) * 3 * chunk + n_freqs * kept)


@dataclass(frozen=True)
class SweepOptions:
    """How steady states are found and sampled.

    Parameters
    ----------
    solver : {"periodic", "marching"}
        Harmonic balance (frequencies it flags are marched) or time marching.
    tol : float
        Steady-state tolerance: largest cycle-to-cycle change of the stick's first
        harmonic, relative to the amplitude (marching).
    max_cycles : int
        Cycles marched at most per frequency.
    cycles, points_per_cycle : int
        Cycles kept and samples per cycle of the returned steady state.
    rtol, atol : float
        Integrator tolerances (on the response scaled by the amplitude): 1e-6 changes the
        gains by ~1e-6 relative against 1e-7, at half the cost.
    batch : int
        Frequencies integrated together.
    threads : int or None
        CasADi map threads per batch (None: one per core).
    axis : str
        A registered excitation axis (`vehicle.excitation`).

    Examples
    --------
    >>> SweepOptions(tol=1e-4).solver
    'periodic'
    """
    solver: str = "periodic"
    tol: float = 1e-3
    max_cycles: int = 400
    cycles: int = 4
    points_per_cycle: int = 64
    rtol: float = 1e-6
    atol: float = 1e-8
    batch: int = 8
    threads: int | None = None
    axis: str = "lateral"

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")


class SweepRunner:
    """Holds one compiled cycle integrator per model and runs settings through it.

    Parameters
    ----------
    pm : PilotModel
        The model to sweep.
    options : SweepOptions, optional
        Solver, tolerances, sampling and axis (default `SweepOptions()`).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> runner = SweepRunner(build_pilot_model(with_pilot=False))
    >>> ds = runner.run(Setting(pilot=False), [2.0])
    >>> bool(ds["converged"].values.all())
    True
    """

    def __init__(self, pm, options: SweepOptions | None = None):
        o = SweepOptions() if options is None else options
        self.pm, self.eq, self.sweep_options = pm, pm.equations(), o
        self.axis = get_axis(o.axis)   # the excitation direction (vehicle.excitation)
        self._ci = None   # the compiled cycle integrator, built on first use (`ci`)
        self._last_params = None   # (key, parameter vector) of the last param_vector call
        self.tol, self.max_cycles, self.batch, self.threads = o.tol, o.max_cycles, o.batch, o.threads
        # "periodic": harmonic balance (analysis.steady.periodic), flagged frequencies marched
        self.solver = o.solver
        self.options = dict(points_per_cycle=o.points_per_cycle, cycles=o.cycles, tol=o.tol,
                            max_cycles=o.max_cycles, rtol=o.rtol, atol=o.atol)
        if o.solver != "marching":   # keeps the store keys of marched units unchanged
            from pilotbdft.analysis.steady.tolerances import ALIAS_TOL, HB_TOL, PIN_DECAY
            self.options.update(solver=o.solver, pin="auto", hb_tol=HB_TOL, pin_decay=PIN_DECAY,
                                alias_tol=ALIAS_TOL)
        if self.axis.name != "lateral":   # likewise for the lateral axis
            self.options["axis"] = {"name": self.axis.name, "direction": self.axis.direction}
        self.stick_index = self.eq.state_slices[pm.stick_state].start

    @property
    def ci(self):
        """The compiled cycle integrator (built when a frequency is first integrated: a
        rerun whose units are all stored never needs it)."""
        if self._ci is None:
            o = self.options
            self._ci = cycle_integrator(self.eq, cycles=o["cycles"],
                                        points_per_cycle=o["points_per_cycle"], axis=self.axis,
                                        rtol=o["rtol"], atol=o["atol"])
        return self._ci

    def warm_up(self):
        """Build, in the calling thread, the functions a first sweep of this model needs
        whatever the setting (the settling integrator; for harmonic balance the Jacobian and
        the native rates), so that the sweeps only evaluate them: a sweep can then run on
        another thread without building CasADi graphs there (about 0.7 s on the pilot)."""
        from pilotbdft.analysis.equilibrium import settle_tools
        settle_tools(self.eq)
        if self.solver == "periodic":
            from pilotbdft.analysis.steady.periodic import prepare_model
            prepare_model(self.eq)

    def param_vector(self, setting: Setting, a0=None, extra=None, initial_state=None):
        """The model's parameter vector for a setting and activations a0; ``extra`` sets
        further named parameters (e.g. another pilot's symbolic data-file quantities), whose
        pose ``initial_state`` (state dict) then starts the operating-point search."""
        values = {"alpha": setting.alpha}
        if self.pm.muscles:
            values.update(kp=setting.kp, kv=setting.kv, a0=np.asarray(a0, float))
        values.update(extra or {})
        x_start = None if initial_state is None else self.eq.state_vector(initial_state)
        # the last one kept: a sweep asks twice (equilibrium, then the run), and each
        # operating point from the reference pose is a ~0.08 s solve
        key = repr((setting, sorted((k, np.asarray(v, float).tolist()) for k, v in values.items()),
                    None if x_start is None else x_start.tolist()))
        last = self._last_params
        if last is None or last[0] != key:   # l_op for the reading, and its operating point
            last = self._last_params = (key, *reflex_point(self.pm, self.eq.param_vector(values),
                                                           x_start, reuse=True))
        return last[1].copy()

    def equilibrium(self, setting: Setting, a0=None, check=None, extra=None, initial_state=None):
        """Static equilibrium of the setting: (state vector, largest remaining rate).

        With the reflex read about the operating point, that point's Newton solution is
        the equilibrium (every rate < 1e-6, the settling tolerance): it is returned as it
        is, without the free response (~0.3 s with building its integrator), which would
        end at the same configuration, rates ~1e-8 off, with the work integrals (which
        nothing depends on) grown by what the muscles did while settling. Else, or when
        Newton did not converge, the free response from the initial pose (`settle`)."""
        setting.check()
        pv = self.param_vector(setting, a0, extra, initial_state)
        op = self._last_params[2]
        if op is not None and op.rate < SETTLE_TOL:
            (check or interrupt.check)()
            return op.x.copy(), op.rate
        x0 = self.pm.initial_state(0.0) if initial_state is None else initial_state
        return settle(self.eq, pv, self.eq.state_vector(x0), tol=SETTLE_TOL, check=check)

    def run(self, setting: Setting, freqs, a0=None, io: SweepIO | None = None,
            model_name="default", start=None, pilot=None) -> xr.Dataset:
        """BDFT of one setting at every frequency (deduplicated, sorted).

        Parameters
        ----------
        setting : Setting
            The neuromuscular setting and the amplitude.
        freqs : array_like
            Frequencies (Hz).
        a0 : array_like, optional
            Activations (None for a model without muscles).
        io : SweepIO, optional
            Units already known and where new ones go (a sweep resumed from stored units
            with their carries repeats the uninterrupted one bit for bit), progress, and
            the check called between chunks.
        model_name : str
            Label of the model in the rows.
        start : tuple, optional
            The equilibrium (x, rate) if known.
        pilot : tuple, optional
            (param_values, initial_state): another pilot run through a model whose
            data-file quantities are symbolic.

        Returns
        -------
        xarray.Dataset
            Gain, phase, spectra and diagnostics over frequency.

        Examples
        --------
        >>> from pilotbdft.pilot.assembly import build_pilot_model
        >>> ds = SweepRunner(build_pilot_model(with_pilot=False)).run(Setting(pilot=False), [1.0, 2.0])
        >>> ds["gain"].dims
        ('frequency',)
        """
        io = SweepIO() if io is None else io
        done, on_unit, progress, check = io.done, io.on_unit, io.progress, io.check
        param_values, initial_state = pilot if pilot is not None else (None, None)
        setting.check()
        freqs = unique_freqs(freqs)
        rows = {k: v[0] for k, v in (done or {}).items()}
        spectra = {k: v[1] for k, v in (done or {}).items()}
        carries = {k: v[2] if len(v) > 2 else None for k, v in (done or {}).items()}
        todo = [f for f in freqs if f not in rows]
        if progress is not None and len(todo) < len(freqs):
            progress.update(len(freqs) - len(todo))
        rate = np.nan if start is None else start[1]
        if todo:
            x_start, rate = start if start is not None else self.equilibrium(
                setting, a0, check, param_values, initial_state)
            pv = self.param_vector(setting, a0, param_values, initial_state)

            def record(ss):
                row, amp = self.unit(setting, ss, model_name)
                rows[freq_key(ss.freq)], spectra[freq_key(ss.freq)] = row, amp
                if on_unit is not None:
                    on_unit(row, amp, getattr(ss, "carry", None))
            problem = SteadyStateProblem(self.ci, x_start, pv, setting.amplitude, self.stick_index)
            march = SweepOptions(tol=self.tol, max_cycles=self.max_cycles, batch=self.batch,
                                 threads=self.threads)
            unit_io = SweepIO(on_unit=record, progress=progress, check=check)
            if self.solver == "periodic":   # imported here: scipy.linalg and the rest cost 0.5 s
                from pilotbdft.analysis.steady.solve import periodic_steady_states as solve
                for block, carry in _blocks(freqs, todo, carries):   # each continued as before
                    solve(problem, block, march, unit_io, carry)
            else:
                steady_states(problem, todo, march, unit_io)
        ds = to_dataset(setting, freqs, rows, spectra, self.options["cycles"], rate)
        ds.attrs.update(axis=self.axis.name, axis_title=self.axis.title)
        return ds

    def unit(self, setting, ss, model_name="default"):
        """The fit row and the spectrum of one steady state."""
        h = fit_harmonic(ss.tau, ss.theta, setting.amplitude)
        row = {"setting": setting.label, "model": model_name, "kp": setting.kp,
               "kv": setting.kv, "alpha": setting.alpha, "amplitude_mps2": setting.amplitude,
               "frequency_hz": ss.freq, "gain_rad_per_mps2": h.gain, "phase_deg": h.phase_deg,
               "residual_rms_rad": h.residual_rms, "outside_power_share": h.outside_share,
               "cycles_used": ss.cycles_used, "converged": bool(ss.converged),
               **_periodic_diagnostics(ss)}
        return row, spectrum(ss.theta, self.options["cycles"])[1]


def _blocks(freqs, todo, carries):
    """The runs of consecutive frequencies still to solve, each with the carry of the
    stored unit just below it (None at the bottom of the band)."""
    out, missing = [], set(todo)
    for i, f in enumerate(freqs):
        if f not in missing:
            continue
        if out and freqs[i - 1] in missing:
            out[-1][0].append(f)
        else:
            out.append(([f], carries.get(freqs[i - 1]) if i > 0 else None))
    return out


def _periodic_diagnostics(ss) -> dict:
    """Harmonic balance's residual, harmonics solved, largest Floquet multiplier modulus,
    whether the conserved quantities were held exactly (1) or to second order (0: the
    drift pin) and the rates' oversampling of a steady state; NaN for a marched one (the
    sweep marches every frequency harmonic balance flags)."""
    if getattr(ss, "harmonics", 0) <= 0:
        return {"hb_residual": np.nan, "harmonics": np.nan, "floquet_max": np.nan,
                "hb_pin_exact": np.nan, "hb_oversample": np.nan}
    mult = getattr(ss, "floquet", None)
    top = float(np.max(np.abs(mult), initial=0.0)) if mult is not None else np.nan
    return {"hb_residual": float(ss.change), "harmonics": int(ss.harmonics), "floquet_max": top,
            "hb_pin_exact": float(bool(getattr(ss, "pin_exact", True))),
            "hb_oversample": int(getattr(ss, "oversample", 1))}


def to_dataset(setting, freqs, rows, spectra, cycles, eq_rate=np.nan) -> xr.Dataset:
    """One setting's BDFT as a Dataset over frequency (and harmonic order for the
    spectrum); rows and spectra are keyed by freq_key."""
    freqs = np.sort(np.asarray(freqs, float))
    keys = [freq_key(f) for f in freqs]
    get = lambda col, typ=float: np.array([typ(rows[k].get(col, np.nan)) if k in rows else np.nan
                                           for k in keys])
    conv = np.array([str(rows[k]["converged"]) in ("True", "1", "true") if k in rows else False
                     for k in keys])
    n_ord = max((len(v) for v in spectra.values()), default=1)
    spec = np.full((len(keys), n_ord), np.nan)
    for i, k in enumerate(keys):
        if k in spectra:
            spec[i, :len(spectra[k])] = spectra[k]
    data = {"gain": ("frequency", get("gain_rad_per_mps2"), {"units": "rad/(m/s^2)"}),
            "phase": ("frequency", get("phase_deg"), {"units": "deg"}),
            "residual_rms": ("frequency", get("residual_rms_rad"), {"units": "rad"}),
            "outside_power_share": ("frequency", get("outside_power_share"), {"units": "1"}),
            "cycles_used": ("frequency", get("cycles_used")),
            "converged": ("frequency", conv),
            "hb_residual": ("frequency", get("hb_residual"), {"units": "1"}),
            "harmonics": ("frequency", get("harmonics")),
            "floquet_max": ("frequency", get("floquet_max"), {"units": "1"}),
            "hb_pin_exact": ("frequency", get("hb_pin_exact"), {"units": "1"}),
            "hb_oversample": ("frequency", get("hb_oversample"), {"units": "1"}),
            "spectrum": (("frequency", "order"), spec, {"units": "rad"})}
    coords = {"frequency": ("frequency", freqs, {"units": "Hz"}),
              "order": ("order", np.arange(n_ord) / cycles,
                        {"units": "1", "long_name": "response / excitation frequency"})}
    # numpy Variables and pandas indexes made directly (io.netcdf): no dask import on the way
    ds = xr.Dataset({k: variable(*v) for k, v in data.items()},
                    coords={k: index_variable(*v) for k, v in coords.items()})
    ds.attrs.update(setting=setting.label, kp=setting.kp, kv=setting.kv, alpha=setting.alpha,
                    amplitude_mps2=setting.amplitude, pilot=int(setting.pilot),
                    equilibrium_max_rate=float(eq_rate))
    return ds


def trend_numbers(ds: xr.Dataset) -> dict:
    """The summary of a swept BDFT by the robust trend metrics (`analysis.metrics`):
    resonance and peak gain of the parabolic peak in log-frequency (not the grid argmax),
    the 90 deg phase crossing, the peak-to-plateau ratio, the gain at 0.8 Hz and the
    largest harmonic distortion below 1 Hz (% of the fundamental); and the largest swept
    gain itself."""
    from pilotbdft.analysis.metrics import trend_metrics
    m = trend_metrics(ds)
    g = ds["gain"].values
    return {"resonance_hz": m["peak_hz"], "peak_gain": m["peak_gain"],
            "max_swept_gain": float(np.nanmax(g)) if np.isfinite(g).any() else float("nan"),
            "phase90_hz": m["phase90_hz"], "peak_to_plateau": m["peak_to_plateau"],
            "low_freq_hz": m["low_freq_hz"], "low_freq_gain": m["low_freq_gain"],
            **{k: v for k, v in m.items() if k.startswith("hd")}}


def save_json(path, obj):
    """Write obj as indented JSON (numpy floats as floats)."""
    Path(path).write_text(json.dumps(obj, indent=2, default=float))
