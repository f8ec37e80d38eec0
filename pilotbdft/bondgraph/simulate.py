"""Simulation of generated equations over a whole horizon.

The default path hands the whole horizon to SUNDIALS (CVODES, or IDAS for models with
implicit equations) through CasADi, with exact Jacobians. `method="scipy"` runs the same
generated functions through `scipy.integrate.solve_ivp` as an independent cross-check.
Results come back as an `xarray.Dataset` with units in attributes.
"""
from __future__ import annotations

import dataclasses
import fnmatch
import time as _time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np
import xarray as xr

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.equations import Equations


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
            try:
                val = spec(t)
            except Exception as exc:
                raise BondGraphError(
                    f"input '{name}': the callable failed on a symbolic time "
                    f"({type(exc).__name__}: {exc}); write it with CasADi functions "
                    "(e.g. lambda t: ca.sin(2*t)), or give sampled (t, values)") from exc
        elif isinstance(spec, tuple) and len(spec) == 2:
            try:
                tt = np.asarray(spec[0], float)
                vv = np.asarray(spec[1], float).reshape(len(tt), -1)
            except (TypeError, ValueError):
                vv = None
            if vv is None or vv.shape[1] != n or tt.ndim != 1 or tt.size < 2 \
                    or np.any(np.diff(tt) <= 0) or not np.all(np.isfinite(vv)):
                raise BondGraphError(f"input '{name}': sampled data must be (t increasing, "
                                     f"at least 2 samples, finite values with {n} columns)")
            val = ca.vertcat(*[ca.interpolant(f"{name}_{k}", "linear", [tt], vv[:, k])(t)
                               for k in range(n)])
        else:
            try:
                val = ca.DM(np.broadcast_to(np.asarray(spec, float), (n,)))
            except (TypeError, ValueError):
                raise BondGraphError(f"input '{name}': give a callable of t, sampled "
                                     f"(t, values) or a constant of {n} values, got {spec!r}") from None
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
    if eq.is_dae:
        method = "idas"
    if not isinstance(method, str) or not ca.has_integrator(method):
        raise BondGraphError(f"unknown integration method {method!r} (use 'cvodes', 'idas', "
                             "'rk', 'collocation', or simulate(method='scipy'))")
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
    try:
        return ca.integrator("F", method, dae, float(t_grid[0]), list(t_grid[1:]), opts)
    except RuntimeError as exc:
        msg = [ln for ln in str(exc).splitlines() if ln.strip()]
        raise BondGraphError(f"cannot build the '{method}' integrator (e.g. 'cvodes', "
                             f"'idas', or simulate(method='scipy')): "
                             f"{msg[-1] if msg else exc}") from exc


@dataclass(frozen=True)
class SimulateOptions:
    """How `simulate` integrates: solver, tolerances, output sampling.

    Parameters
    ----------
    method : str
        A CasADi integrator ("cvodes", "idas", "rk", "collocation"; models with implicit
        equations always use "idas") or "scipy" (`solve_ivp` BDF, a cross-check).
    rtol, atol : float
        Relative and absolute tolerances.
    n_out : int
        Number of output times on [0, t_end] when no `t_grid` is given.
    max_num_steps : int
        SUNDIALS' step limit per output interval.
    integrator_options : dict or None
        More CasADi integrator options (they take precedence).

    Examples
    --------
    >>> SimulateOptions(rtol=1e-10).casadi_options()["max_num_steps"]
    200000
    """
    method: str = "cvodes"
    rtol: float = 1e-8
    atol: float = 1e-10
    n_out: int = 501
    max_num_steps: int = 200000
    integrator_options: dict | None = None

    def casadi_options(self) -> dict:
        """The CasADi integrator options besides the tolerances.

        Returns
        -------
        dict
            ``max_num_steps`` updated with `integrator_options`.

        Examples
        --------
        >>> SimulateOptions(integrator_options={"max_num_steps": 10}).casadi_options()
        {'max_num_steps': 10}
        """
        return {"max_num_steps": self.max_num_steps, **(self.integrator_options or {})}


def _simulate_options(solver: dict) -> SimulateOptions:
    """`options=` (SimulateOptions, or a dict of CasADi options as before) with field
    keywords on top."""
    base = solver.pop("options", None)
    if base is None:
        base = SimulateOptions()
    elif not isinstance(base, SimulateOptions):
        base = SimulateOptions(integrator_options=dict(base))
    try:
        return dataclasses.replace(base, **solver)
    except TypeError as exc:  # an unknown keyword
        raise TypeError(f"simulate(): {exc}") from None


def _time_grid(t_end, t_grid, n_out) -> np.ndarray:
    if t_grid is None:
        try:
            t_end_f = float(t_end)
        except (TypeError, ValueError):
            t_end_f = float("nan")
        if not np.isfinite(t_end_f) or t_end_f <= 0:
            raise BondGraphError(f"t_end must be a positive number, got {t_end!r}")
        t_grid = np.linspace(0.0, t_end_f, int(n_out))
    try:
        t_grid = np.asarray(t_grid, float)
    except (TypeError, ValueError):
        raise BondGraphError("t_grid must be an increasing 1-D array of numbers") from None
    if t_grid.ndim != 1 or t_grid.size < 2 or np.any(np.diff(t_grid) <= 0) \
            or not np.all(np.isfinite(t_grid)):
        raise BondGraphError("t_grid must be an increasing 1-D array with at least 2 points")
    return t_grid


def simulate(eq: Equations, t_end=None, t_grid=None, x0=None, params=None, inputs=None,
             outputs=None, **solver) -> xr.Dataset:
    """Integrate the model over [0, t_end] (or over `t_grid`).

    Parameters
    ----------
    eq : Equations
        Generated equations (`bondgraph.generate`).
    t_end : float, optional
        End time (s); the outputs are at `n_out` evenly spaced times from 0.
    t_grid : array_like, optional
        Increasing output times (s), instead of `t_end`.
    x0, params : dict or array_like, optional
        Initial states and parameters, by name (defaults from the model) or as vectors.
    inputs : dict, optional
        Input name -> callable of t (CasADi-compatible, e.g. using ca.sin), sampled
        (t, values) or a constant; missing inputs are 0.
    outputs : str or list of str, optional
        Names or glob patterns of eq.outputs (default: the energies).
    **solver
        ``options=SimulateOptions(...)`` and/or its fields as keywords (``rtol=1e-10``,
        ``method="scipy"``, ``n_out=201``), which override it. A plain dict as
        ``options`` is taken as CasADi integrator options.

    Returns
    -------
    xarray.Dataset
        ``state:<name>`` per state and the chosen outputs over ``time`` (units in attributes;
        attributes ``method``, ``wall_time_s``, ``model``).

    Examples
    --------
    >>> from pilotbdft.bondgraph import C, I, Model, One, generate
    >>> m = Model("oscillator")
    >>> j = m.add(One("j"))
    >>> _ = m.bond(j, m.add(I("mass", 1.0, init=1.0))), m.bond(j, m.add(C("spring", 1.0)))
    >>> ds = simulate(generate(m), 3.14159, options=SimulateOptions(rtol=1e-10, n_out=3))
    >>> round(float(ds["state:mass"][-1, 0]), 4)
    -1.0
    """
    o = _simulate_options(solver)
    t_grid = _time_grid(t_end, t_grid, o.n_out)
    xv = eq.state_vector(x0) if isinstance(x0, (dict, type(None))) else _vector(x0, eq.nx, "x0")
    pv = eq.param_vector(params) if isinstance(params, (dict, type(None))) \
        else _vector(params, eq.p.numel(), "params")
    names = _select_outputs(eq, outputs)
    tic = _time.perf_counter()
    X, Z = _integrate(eq, t_grid, xv, pv, inputs or {}, o)
    elapsed = _time.perf_counter() - tic
    if not np.all(np.isfinite(X)):
        raise BondGraphError("integration produced non-finite states (the model diverged)")
    return _dataset(eq, t_grid, X, Z, pv, inputs or {}, names, o.method, elapsed)


def _integrate(eq, t_grid, xv, pv, inputs, o: SimulateOptions):
    """States X (and algebraic variables Z, or None) at every time of t_grid."""
    if eq.nx == 0 and not eq.is_dae:   # nothing to integrate (e.g. a purely resistive graph)
        return np.zeros((0, t_grid.size)), None
    if o.method == "scipy":
        return _simulate_scipy(eq, t_grid, xv, pv, inputs, o.rtol, o.atol), None
    F = build_integrator(eq, t_grid, inputs, o.method, o.rtol, o.atol, o.casadi_options())
    args = {"x0": xv, "p": pv}
    if eq.is_dae:
        args["z0"] = _consistent_z0(eq, t_grid[0], xv, pv, inputs)
    try:
        sol = F(**args)
    except RuntimeError as exc:
        raise BondGraphError(f"integration failed ({o.method}): {str(exc).splitlines()[-1]}") from exc
    X = np.hstack([xv[:, None], np.array(sol["xf"])])
    Z = np.hstack([np.reshape(args["z0"], (-1, 1)), np.array(sol["zf"])]) if eq.is_dae else None
    return X, Z


def _consistent_z0(eq, t0, xv, pv, inputs):
    """Algebraic variables consistent with x0 (Newton from 0): IDAS' own initial-condition
    search, started from z = 0 with tight tolerances, often fails on nonlinear loops. If
    Newton fails too, z = 0 with a warning (IDAS then tries from there)."""
    nz = eq.z.numel()
    z = ca.SX.sym("z", nz)
    u0 = _numeric_inputs(eq, inputs)(float(t0))
    try:
        alg = eq.dae_function()(float(t0), xv, z, u0, pv)[1]
        rf = ca.rootfinder("z0", "newton", ca.Function("g", [z], [alg]),
                           {"max_iter": 100, "abstol": 1e-12, "error_on_fail": False})
        z0 = np.array(rf(np.zeros(nz)), dtype=float).ravel()
        why = (None if rf.stats().get("success", True) and np.all(np.isfinite(z0))
               else f"Newton: {rf.stats().get('return_status') or 'not converged'}")
    except RuntimeError as exc:
        why = str(exc).strip().splitlines()[-1] if str(exc).strip() else "Newton failed"
    if why is None:
        return z0
    warnings.warn(f"no algebraic variables consistent with x0 found ({why}); IDAS starts "
                  "from z = 0", RuntimeWarning, stacklevel=3)
    return np.zeros(nz)


def _vector(value, n, what):
    try:
        arr = np.asarray(value, float).ravel()
    except (TypeError, ValueError):
        raise BondGraphError(f"{what}: expected {n} numbers or a dict by name") from None
    if arr.size != n:
        raise BondGraphError(f"{what}: expected {n} values, got {arr.size}")
    return arr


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
