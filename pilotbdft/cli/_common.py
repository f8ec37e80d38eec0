"""Shared pieces of the command line: the user-error type, option helpers, loaders."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["UserError", "floats", "load_params", "freqs_of", "progress", "a0_for",
           "write_netcdf", "model_opt", "runner_and_a0", "DEFAULT_SETTINGS"]

DEFAULT_SETTINGS = [(0.5, 1.0), (1.25, 5.0)]   # the chapter's (kp, alpha) pairs of Fig. 3-17


class UserError(Exception):
    """A mistake in the user's input: reported as one line, exit code 2."""


def floats(text, name):
    """Parse "0.5" or "0,0.5,1.25" into finite floats, naming the option on error."""
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--{name}: expected a number or a comma list, got '{text}'") from None
    if not vals or not all(np.isfinite(vals)):
        raise UserError(f"--{name}: expected finite numbers, got '{text}'")
    return vals


def load_params(args):
    """The pilot data of --model (default: the bundled pilot), with --with-deltoid applied."""
    from ..pilot.params import PilotDataError, load_pilot
    try:
        params = load_pilot(getattr(args, "model", None))
        if getattr(args, "with_deltoid", False):
            params = params.with_changes({"muscles": {k: {"enabled": True}
                                                      for k in ("DELT1", "DELT2", "DELT3")}})
        return params
    except (PilotDataError, FileNotFoundError, OSError) as exc:
        raise UserError(f"model file: {exc}") from None


def freqs_of(args):
    """The --freqs option as an array of frequencies in Hz."""
    from ..analysis.bdft import parse_freqs
    try:
        return parse_freqs(args.freqs)
    except ValueError as exc:
        raise UserError(f"--freqs: {exc}") from None


def progress(total, desc):
    """A progress bar on stderr (hidden when not a terminal and trivially short)."""
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="freq", leave=True, file=sys.stderr,
                disable=not sys.stderr.isatty() and total < 2)


def a0_for(pm, args, kp, kv, alpha, out):
    """Activations a0 from --a0 (value or JSON/CSV file) or the optimiser, cached by setting."""
    from ..analysis.optimize import cached_activations
    n = len(pm.muscles)
    if getattr(args, "a0", None):
        spec = args.a0
        path = Path(spec)
        if path.exists():
            try:
                if path.suffix == ".json":
                    data = json.loads(path.read_text())
                    vals = [float(v) for v in (data["a0"] if isinstance(data, dict) else data)]
                else:
                    vals = [float(line.split(",")[-1]) for line in path.read_text().splitlines()[1:] if line.strip()]
            except (ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
                raise UserError(f"--a0 {spec}: cannot read activations ({exc})") from None
        else:
            vals = floats(spec, "a0")
            vals = vals * n if len(vals) == 1 else vals
        if len(vals) != n:
            raise UserError(f"--a0: need {n} activations (or one for all), got {len(vals)}")
        bad = [v for v in vals if not 0 <= v <= 1]
        if bad:
            raise UserError(f"--a0: activations must lie in [0, 1], got {bad[0]:g}")
        return np.asarray(vals, float), None
    cache = Path(args.cache) if getattr(args, "cache", None) else Path(out) / "cache"
    t0 = time.perf_counter()
    print(f"  optimising a0 for kp={kp:g}, alpha={alpha:g} (gradient method, cached in {cache}) ...",
          file=sys.stderr, flush=True)
    res = cached_activations(pm, cache, kp=kp, kv=kv, alpha=alpha,
                             method=getattr(args, "method", "gradient") or "gradient")
    print(f"  a0 ready in {time.perf_counter() - t0:.1f} s (J = {res.J:.4g})", file=sys.stderr)
    return np.asarray(res.a0, float), res


def write_netcdf(results, path):
    """Write one or several BDFT datasets to a netCDF file (CSV stays the primary record)."""
    import xarray as xr
    try:
        if len(results) == 1 and "setting" not in results[0].attrs:
            combined = results[0]
        else:
            combined = xr.concat([r.expand_dims(setting=[r.attrs["setting"]]) for r in results],
                                 dim="setting", join="outer", combine_attrs="drop")
        combined.to_netcdf(path)
    except Exception as exc:  # netCDF backends are optional; CSV is the primary record
        print(f"  note: netCDF not written ({exc}); CSV files hold the same data", file=sys.stderr)




def runner_and_a0(args, out):
    """The pilot model, a sweep runner for it, and a0(kp, kv, alpha) by the --a0 policy."""
    from ..analysis.sweep import SweepRunner
    from ..pilot.assembly import build_pilot_model
    pm = build_pilot_model(load_params(args))
    runner = SweepRunner(pm, tol=getattr(args, "tol", 1e-3))

    def a0_of(kp, kv, alpha):
        return a0_for(pm, args, kp, kv, alpha, out)[0]
    return pm, runner, a0_of


def model_opt(sp):
    """The options every model-building command takes."""
    sp.add_argument("--model", help="pilot data file (TOML); default: the bundled pilot")
    sp.add_argument("--with-deltoid", action="store_true", help="add the 3 deltoid bundles")
