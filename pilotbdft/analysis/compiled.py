"""One compiled integrator per model, reused for every frequency and setting.

Forced responses are integrated in cycle time tau = f t, so the excitation is
a(tau) = A sin(2 pi tau) along a chosen airframe axis and the ODE is dx/dtau = f(x)/freq:
frequency and amplitude become parameters, the output grid (N points per cycle) is fixed,
and a single CVODES integrator serves the whole sweep. The axis is any registered excitation
axis (see `excitation`). Batches (frequencies) run through
CasADi `map` on threads, one per core.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pilotbdft.vehicle.excitation import Axis, get_axis
from pilotbdft.analysis.native import native_library
from pilotbdft.analysis.solver_errors import SUNDIALS_QUIET

__all__ = ["CycleIntegrator", "cycle_integrator", "CvodesOptions", "free_integrator", "native_oracle",
           "with_adjoint"]



@dataclass
class CycleIntegrator:
    """F(x0, p_model, freq, amp) -> states at tau = 1/N, 2/N, ..., cycles. F is built on
    first use (~0.7 s for the pilot): harmonic balance needs only the grid and the model,
    and marches (with F) just the frequencies it flags."""
    eq: object
    cycles: int
    points_per_cycle: int
    axis: Axis
    rtol: float = 1e-6
    atol: float = 1e-8
    _F: ca.Function = field(default=None, repr=False)

    @property
    def F(self) -> ca.Function:
        if getattr(self.eq, "delay_line", None) is not None:   # it would march d = 0: no delay
            raise ValueError("the model has a reflex delay, which CVODES' cycle integrator "
                             "cannot take: march it with analysis.steady.delay_march")
        if self._F is None:
            self._F = _cycles_function(self.eq, self.cycles, self.points_per_cycle, self.axis,
                                       self.rtol, self.atol)
        return self._F

    def batch(self, n: int, threads: int | None = None) -> ca.Function:
        threads = threads or max(1, min(n, os.cpu_count() or 1))
        return self.F.map(n, "thread", threads) if n > 1 else self.F


def cycle_integrator(eq, cycles=4, points_per_cycle=64, axis="lateral", rtol=1e-6,
                     atol=1e-8) -> CycleIntegrator:
    """The integrator works on the scaled deviation eta = (x - x_ref) / amp from a reference
    state (the static equilibrium), so CVODES' tolerances apply to the response itself,
    whatever its amplitude, and not to the large static offsets it rides on."""
    return CycleIntegrator(eq, cycles, points_per_cycle, get_axis(axis), rtol, atol)


def _cycles_function(eq, cycles, points_per_cycle, ax, rtol, atol) -> ca.Function:
    tau = ca.MX.sym("tau")
    eta = ca.MX.sym("eta", eq.nx)
    p = ca.MX.sym("p", eq.p.numel())
    freq, amp = ca.MX.sym("freq"), ca.MX.sym("amp")
    xref = ca.MX.sym("xref", eq.nx)
    u = ca.MX.zeros(eq.u.numel(), 1)
    sl = eq.input_slices["airframe_accel"]
    u[sl.start:sl.stop] = amp * ca.sin(2 * ca.pi * tau) * ca.DM(ax.vector())
    ode = eq.function()(tau / freq, xref + amp * eta, u, p) / (freq * amp)
    grid = list(np.arange(1, cycles * points_per_cycle + 1) / points_per_cycle)
    pall = ca.vertcat(p, freq, amp, xref)
    integ = ca.integrator("cycles", "cvodes", {"x": eta, "p": pall, "t": tau, "ode": ode},
                          0.0, grid, {"abstol": atol, "reltol": rtol, "max_num_steps": 100000,
                           **SUNDIALS_QUIET})
    x0 = ca.MX.sym("x0", eq.nx)
    etaf = integ(x0=(x0 - xref) / amp, p=pall)["xf"]
    out = ca.repmat(xref, 1, len(grid)) + amp * etaf
    return ca.Function("forced", [x0, p, freq, amp, xref], [out],
                       ["x0", "p", "freq", "amp", "xref"], ["x"])


@dataclass(frozen=True)
class CvodesOptions:
    """How `free_integrator` sets up CVODES, besides its tolerances.

    Parameters
    ----------
    forward_ad : bool
        Forward sensitivities instead of adjoint ones (cheaper for few parameters).
    max_num_steps : int
        Bounds the work (and so the time) of one call: the adjoint (backward) problem of
        a stiff model needs many more steps than CVODES' default.
    interpolation : str or None
        How the adjoint solve interpolates the forward trajectory (None: CVODES'
        "hermite"; or "polynomial").
    linear_solver : str
        CVODES' linear solver: "csparse" (sparse direct) or "lapacklu" (dense: faster at
        tens of states).
    native : bool
        The right-hand side and the functions CVODES derives from it (Jacobian, adjoint
        right-hand side and quadratures) as native code (`native_oracle`).

    Examples
    --------
    >>> CvodesOptions(linear_solver="lapacklu").max_num_steps
    1000000
    """
    forward_ad: bool = False
    max_num_steps: int = 1000000
    interpolation: str | None = None
    linear_solver: str = "csparse"
    native: bool = False


def free_integrator(eq, t_grid, rtol=1e-7, atol=1e-9, quadrature=None,
                    options: CvodesOptions | None = None, **changes) -> ca.Function:
    """Free response (no excitation) on t_grid, with an optional quadrature.

    Parameters
    ----------
    eq : Equations
        The model (`eq.xdot` in `eq.t`, `eq.x`, `eq.u`, `eq.p`; the inputs set to zero).
    t_grid : array_like
        Times; the integrator's outputs are at t_grid[1:].
    rtol, atol : float
        CVODES' tolerances.
    quadrature : casadi.SX, optional
        q' = quadrature(x, p), integrated along (output "qf").
    options : CvodesOptions, optional
        Sensitivities, step limit, interpolation, linear solver, native code.
    **changes
        Fields of `options` to replace, e.g. ``max_num_steps=3``.

    Returns
    -------
    casadi.Function
        The CVODES integrator (x0, p) -> (xf, qf).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    >>> eq = SimpleNamespace(t=t, x=x, u=u, p=p, xdot=-p * x)
    >>> F = free_integrator(eq, [0.0, 1.0], 1e-10, 1e-12)
    >>> round(float(F(x0=1.0, p=2.0)["xf"]), 8)
    0.13533528
    """
    base = CvodesOptions() if options is None else options
    try:
        o = dataclasses.replace(base, **changes)
    except TypeError as exc:   # an unknown keyword
        raise TypeError(f"free_integrator(): {exc}") from None
    t = ca.SX.sym("t")
    ode = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.vertcat(t, ca.SX.zeros(eq.u.shape)))
    quad = ca.SX(0, 1) if quadrature is None else quadrature
    empty = ca.SX(0, 1)
    oracle = ca.Function("dae", [t, eq.x, empty, eq.p, empty], [ode, empty, quad, empty],
                         ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])
    # the adjoint (backward) problem of a stiff model needs many more steps than CVODES' default
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": int(o.max_num_steps),
            "linear_solver": o.linear_solver,  # direct: the backward solve stalls with CasADi's default
            **SUNDIALS_QUIET}
    if o.forward_ad:  # forward sensitivities instead of adjoint (cheaper for few parameters)
        opts["ad_weight"] = 0.0
    if o.interpolation:
        opts["interpolation_type"] = o.interpolation
    if o.native:
        oracle = native_oracle(oracle, opts)
    return ca.integrator("free", "cvodes", oracle, float(t_grid[0]), list(t_grid[1:]), opts)


def with_adjoint(F: ca.Function) -> ca.Function:
    """The integrator F with one adjoint direction: one call solves forward and backward.

    CasADi builds this integrator for F's reverse mode (`F.reverse(1)` calls it), so its
    adjoint outputs are the gradient an MX graph of F would give. Called directly, from
    Python, a failed solve raises without CasADi printing the failing inner call's inputs
    on stderr, which its nested-call path does (tens of kB per failure for the pilot). Its
    forward solve is not F's step for step (the pilot's cost: 216 against 227 steps, qf
    1e-6 apart at rtol 1e-6), so a value to compare with F's comes from F.

    Parameters
    ----------
    F : casadi.Function
        A CVODES integrator, as from `free_integrator`.

    Returns
    -------
    casadi.Function
        (x0, p, adj_xf, adj_qf, ...) -> (xf, qf, adj_x0, adj_p, ...): F's outputs, and
        the adjoint sensitivities of ``adj_xf . xf + adj_qf . qf`` in x0 and p.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    >>> eq = SimpleNamespace(t=t, x=x, u=u, p=p, xdot=-p * x)
    >>> A = with_adjoint(free_integrator(eq, [0.0, 1.0], 1e-10, 1e-12))
    >>> out = A(x0=1.0, p=2.0, adj_xf=1.0)   # d/dp exp(-p) at p = 2: -exp(-2)
    >>> round(float(out["adj_p"]), 8)
    -0.13533528
    """
    found = [f for f in F.reverse(1).find_functions() if f.class_name() == F.class_name()]
    if len(found) != 1:
        raise RuntimeError(f"with_adjoint(): {F.name()}'s reverse mode holds {len(found)} "
                           f"integrators of its class, not one")
    return found[0]


def native_oracle(oracle: ca.Function, opts: dict) -> ca.Function:
    """The DAE `oracle` of a CVODES integrator as native code, with the functions CVODES
    derives from it for a solve with adjoint sensitivities (daeF, jacF, quadF, daeB,
    quadB, adj1_dae) in the same library, where the integrator finds them by name:
    the same operations as CasADi's VM, ~3x faster on the pilot. Compiled on first need
    (`analysis.native`: 7.7 s for the pilot at -O0; `pilotbdft compile` builds it at -O1,
    24.7 s; benchmarks/README.md); `oracle` itself without a compiler."""
    def derived():
        F = ca.integrator("free", "cvodes", oracle, 0.0, [1.0], opts)
        fns = [*F.find_functions(), *F.reverse(1).find_functions()]
        return list({f.name(): f for f in fns if f.class_name() == "SXFunction"}.values())
    # the derived functions follow from the oracle (and CasADi's version, in the key)
    lib = native_library("cvodes_" + oracle.name(), "cvodes adjoint\n" + oracle.serialize(),
                         derived)
    return oracle if lib is None else ca.external(oracle.name(), lib)
