"""Simulation of generated equations over a whole horizon.

The default path hands the whole horizon to SUNDIALS (CVODES, or IDAS for models with
implicit equations) through CasADi, with exact Jacobians. `method="scipy"` runs the same
generated functions through `scipy.integrate.solve_ivp` as an independent cross-check.
Results come back as an `xarray.Dataset` with units in attributes.
"""
from __future__ import annotations

import fnmatch
import time as _time

import casadi as ca
import numpy as np
import xarray as xr

from ._core import BondGraphError
from .equations import Equations


def _input_expr(eq: Equations, inputs: dict, t):
    """Inputs as CasADi expressions of time t (MX): callables or sampled (t, values)."""
    unknown = set(inputs) - set(eq.input_names)
    if unknown:
        raise BondGraphError(f"unknown input(s) {sorted(unknown)} (model inputs: {eq.input_names})")
    parts = []
    for name in eq.input_names:
        sl = eq.input_slices[name]
        n = sl.stop - sl.start
        spec = inputs.get(name, 0.0)
        if callable(spec):
            val = spec(t)
        elif isinstance(spec, tuple) and len(spec) == 2:
            tt, vv = np.asarray(spec[0], float), np.asarray(spec[1], float).reshape(len(spec[0]), -1)
            if vv.shape[1] != n or tt.ndim != 1 or np.any(np.diff(tt) <= 0):
                raise BondGraphError(f"input '{name}': sampled data must be (t increasing, "
                                     f"values with {n} columns)")
            val = ca.vertcat(*[ca.interpolant(f"{name}_{k}", "linear", [tt], vv[:, k])(t)
                               for k in range(n)])
        else:
            val = ca.DM(np.broadcast_to(np.asarray(spec, float), (n,)))
        val = ca.reshape(ca.MX(val) if not isinstance(val, ca.MX) else val, -1, 1)
        if val.numel() != n:
            raise BondGraphError(f"input '{name}' needs {n} values, got {val.numel()}")
        parts.append(val)
    return ca.vertcat(*parts) if parts else ca.MX(0, 1)


def _select_outputs(eq: Equations, outputs) -> list:
    if outputs is None:
        return [k for k in eq.outputs if k.endswith(".energy")]
    if isinstance(outputs, str):
        outputs = [outputs]
    chosen = []
    for pattern in outputs:
        hits = [k for k in eq.outputs if fnmatch.fnmatchcase(k, pattern)]
        if not hits:
            raise BondGraphError(f"no output matches '{pattern}'")
        chosen.extend(h for h in hits if h not in chosen)
    return chosen


def build_integrator(eq: Equations, t_grid, inputs=None, method="cvodes", rtol=1e-8,
                     atol=1e-10, options=None):
    """A CasADi integrator F(x0, p) -> states on t_grid (excluding t0)."""
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", eq.nx)
    p = ca.MX.sym("p", eq.p.numel())
    u = _input_expr(eq, inputs or {}, t)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 200000}
    opts.update(options or {})
    if eq.is_dae:
        z = ca.MX.sym("z", eq.z.numel())
        xdot, alg = eq.dae_function()(t, x, z, u, p)
        dae = {"x": x, "z": z, "p": p, "t": t, "ode": xdot, "alg": alg}
        method = "idas"
    else:
        dae = {"x": x, "p": p, "t": t, "ode": eq.function()(t, x, u, p)}
    t_grid = np.asarray(t_grid, float)
    return ca.integrator("F", method, dae, float(t_grid[0]), list(t_grid[1:]), opts)


def simulate(eq: Equations, t_end=None, t_grid=None, n_out=501, x0=None, params=None,
             inputs=None, outputs=None, method="cvodes", rtol=1e-8, atol=1e-10,
             options=None) -> xr.Dataset:
    """Integrate the model. `x0`/`params` are dicts by name (defaults from the model);
    `inputs` maps input names to callables of t (CasADi-compatible, e.g. using ca.sin)
    or sampled (t, values). `outputs` are names or glob patterns of eq.outputs."""
    if t_grid is None:
        if t_end is None or not np.isfinite(t_end) or t_end <= 0:
            raise BondGraphError(f"t_end must be a positive number, got {t_end}")
        t_grid = np.linspace(0.0, float(t_end), int(n_out))
    t_grid = np.asarray(t_grid, float)
    if t_grid.ndim != 1 or t_grid.size < 2 or np.any(np.diff(t_grid) <= 0):
        raise BondGraphError("t_grid must be an increasing 1-D array with at least 2 points")
    xv = eq.state_vector(x0) if isinstance(x0, (dict, type(None))) else np.asarray(x0, float)
    pv = eq.param_vector(params) if isinstance(params, (dict, type(None))) else np.asarray(params, float)
    names = _select_outputs(eq, outputs)
    tic = _time.perf_counter()
    if method == "scipy":
        X = _simulate_scipy(eq, t_grid, xv, pv, inputs or {}, rtol, atol)
        Z = None
    else:
        F = build_integrator(eq, t_grid, inputs, method, rtol, atol, options)
        args = {"x0": xv, "p": pv}
        if eq.is_dae:
            args["z0"] = np.zeros(eq.z.numel())
        try:
            sol = F(**args)
        except RuntimeError as exc:
            raise BondGraphError(f"integration failed ({method}): {str(exc).splitlines()[-1]}") from None
        X = np.hstack([xv[:, None], np.array(sol["xf"])])
        Z = np.hstack([np.array(sol["zf"])[:, :1], np.array(sol["zf"])]) if eq.is_dae else None
    elapsed = _time.perf_counter() - tic
    if not np.all(np.isfinite(X)):
        raise BondGraphError("integration produced non-finite states (the model diverged)")
    return _dataset(eq, t_grid, X, Z, pv, inputs or {}, names, method, elapsed)


def _simulate_scipy(eq, t_grid, xv, pv, inputs, rtol, atol):
    from scipy.integrate import solve_ivp
    if eq.is_dae:
        raise BondGraphError("the scipy path handles explicit ODEs only")
    f = eq.function()
    jac = ca.Function("dfdx", [eq.t, eq.x, eq.u, eq.p], [ca.jacobian(eq.xdot, eq.x)])
    u_of_t = _numeric_inputs(eq, inputs)
    sol = solve_ivp(lambda t, x: np.array(f(t, x, u_of_t(t), pv)).ravel(),
                    (t_grid[0], t_grid[-1]), xv, method="BDF", t_eval=t_grid,
                    rtol=rtol, atol=atol,
                    jac=lambda t, x: np.array(jac(t, x, u_of_t(t), pv)))
    if not sol.success:
        raise BondGraphError(f"scipy integration failed: {sol.message}")
    return sol.y


def _numeric_inputs(eq, inputs):
    t = ca.MX.sym("t")
    fn = ca.Function("u", [t], [_input_expr(eq, inputs, t)])
    return lambda tt: np.array(fn(tt)).ravel()


def _dataset(eq, t_grid, X, Z, pv, inputs, names, method, elapsed):
    data = {}
    for name in eq.state_names:
        sl = eq.state_slices[name]
        data[f"state:{name}"] = (("time", f"dim_{name}"), X[sl].T)
    if names:
        fout, names_, sizes = eq.output_function(names)
        u_fn = _numeric_inputs(eq, inputs)
        U = np.column_stack([u_fn(tt) for tt in t_grid]) if eq.u.numel() else np.zeros((0, len(t_grid)))
        N = len(t_grid)
        args = [t_grid[None, :], X] + ([Z] if Z is not None else []) + [U, np.repeat(pv[:, None], N, 1)]
        Y = np.array(fout.map(N)(*args))
        i = 0
        for name, n in zip(names_, sizes):
            block = Y[i:i + n].T
            i += n
            data[name] = (("time",), block[:, 0]) if n == 1 else (("time", f"dim_{name}"), block)
    ds = xr.Dataset(data, coords={"time": ("time", t_grid, {"units": "s"})})
    for k in ds.data_vars:
        if k.endswith(".power"):
            ds[k].attrs["units"] = "W"
        elif k.endswith(".energy"):
            ds[k].attrs["units"] = "J"
    ds.attrs.update(method=method, wall_time_s=elapsed, model=eq.model.name)
    return ds
