"""Baseline implementations for the bond-graph engine benchmark.

The benchmark system is a 1-D chain of ``n`` masses joined by springs with
parallel dampers; the first mass is driven by a force:

* ``n`` masses, ``m_i = M = 1 kg``;
* ``n - 1`` linear springs, ``k = 100 N/m``, between masses ``i`` and ``i+1``,
  each with a parallel linear damper ``c = 0.5 N*s/m``;
* force ``F(t) = sin(2*pi*f*t) N`` with ``f = 1 Hz`` on mass 0;
* initial state zero; simulate ``10 s`` with ``rtol = 1e-6``, ``atol = 1e-8``.

State vector (``2n - 1`` entries, 39 for ``n = 20``), ordered as
BondGraphTools orders it for the bond graph built in
:func:`build_bgt_chain`::

    x = [p_0, ..., p_{n-1}, q_0, ..., q_{n-2}]

``p_i`` is the momentum of mass ``i``; ``q_j = u_j - u_{j+1}`` is the
compression of spring ``j`` (the displacement of mass ``j`` minus that of
mass ``j+1``).  With ``v = p / M`` and spring/damper force
``s_j = k q_j + c (v_j - v_{j+1})`` (positive in compression)::

    dq_j/dt = v_j - v_{j+1}
    dp_i/dt = F(t) [i == 0] + s_{i-1} [i > 0] - s_i [i < n-1]

Two baselines are provided:

1. :func:`scipy_chain_simulate` -- the hand-written vectorised NumPy
   right-hand side :func:`chain_rhs_numpy` integrated by
   ``scipy.integrate.solve_ivp(method="BDF")``.  On purpose no Jacobian is
   passed: SciPy's BDF then builds a dense Jacobian by finite differences.
   This is the plain "hand-written RHS" baseline.  The analytic Jacobian
   (:func:`chain_jacobian`) is available, but it is used only when a caller
   asks for it (``jac="analytic"``); report both results if you use it.
2. :func:`bgt_chain_equation_time` -- wall time for BondGraphTools 0.4.6 to
   build the same chain and derive its equations via the
   ``BondGraph.constitutive_relations`` property (which calls
   ``BondGraph.system_model()``: symbolic reduction to ``dx_i - f_i(x, u)``
   form; its cost is mostly in the Smith normal form done with SymPy
   matrices).

Run ``python benchmarks/baselines.py [--skip-bgt-over 20]`` to print the
times for n = 10, 20, 40.
"""

from __future__ import annotations

import argparse
import io
import contextlib
import statistics
import time
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

__all__ = [
    "MASS",
    "STIFFNESS",
    "DAMPING",
    "FORCE_FREQ_HZ",
    "chain_rhs_numpy",
    "chain_jacobian",
    "chain_x0",
    "chain_energy",
    "chain_total_momentum",
    "scipy_chain_simulate",
    "build_bgt_chain",
    "bgt_chain_equation_time",
]

MASS = 1.0  # kg, every mass
STIFFNESS = 100.0  # N/m, every spring
DAMPING = 0.5  # N*s/m, every damper (parallel to its spring)
FORCE_FREQ_HZ = 1.0  # F(t) = sin(2*pi*FORCE_FREQ_HZ*t) on mass 0


def _sine_force(t: float) -> float:
    return np.sin(2.0 * np.pi * FORCE_FREQ_HZ * t)


def chain_x0(n: int) -> np.ndarray:
    """Initial state of the benchmark: zeros of length ``2n - 1``."""
    if n < 1:
        raise ValueError("n must be >= 1")
    return np.zeros(2 * n - 1)


def chain_rhs_numpy(
    n: int,
    m: float = MASS,
    k: float = STIFFNESS,
    c: float = DAMPING,
    force: Callable[[float], float] | None = _sine_force,
) -> Callable[[float, np.ndarray], np.ndarray]:
    """Return the vectorised right-hand side ``f(t, x)`` of the chain.

    ``x = [p_0..p_{n-1}, q_0..q_{n-2}]`` (see module docstring).  The defaults
    are the benchmark model; ``c=0`` and ``force=None`` give the free,
    undamped chain (used by the physics tests).  No Python loop over masses.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    inv_m = 1.0 / m

    def f(t: float, x: np.ndarray) -> np.ndarray:
        p = x[:n]
        q = x[n:]
        v = p * inv_m
        dv = v[:-1] - v[1:]  # relative velocity of each spring
        s = k * q + c * dv  # spring + damper force (compression positive)
        dx = np.empty_like(x, dtype=np.result_type(x, float))
        dp = dx[:n]
        dp[:] = 0.0
        dp[:-1] -= s
        dp[1:] += s
        if force is not None:
            dp[0] += force(t)
        dx[n:] = dv
        return dx

    return f


def chain_jacobian(
    n: int, m: float = MASS, k: float = STIFFNESS, c: float = DAMPING
) -> np.ndarray:
    """Constant analytic Jacobian ``df/dx`` (dense, ``(2n-1, 2n-1)``).

    Not used by the default baseline (see module docstring).
    """
    N = 2 * n - 1
    J = np.zeros((N, N))
    # D: (n-1, n) incidence, dv = D @ v
    D = np.zeros((n - 1, n))
    idx = np.arange(n - 1)
    D[idx, idx] = 1.0
    D[idx, idx + 1] = -1.0
    # dp = -D^T s,  s = k q + (c/m) D p
    J[:n, :n] = -(c / m) * D.T @ D
    J[:n, n:] = -k * D.T
    J[n:, :n] = D / m
    return J


def chain_energy(x: np.ndarray, n: int, m: float = MASS, k: float = STIFFNESS) -> np.ndarray:
    """Total stored energy ``sum p^2/(2m) + sum k q^2 / 2``.

    ``x`` is a state vector or an array of shape ``(2n-1, n_times)``.
    """
    x = np.asarray(x)
    return 0.5 * np.sum(x[:n] ** 2, axis=0) / m + 0.5 * k * np.sum(x[n:] ** 2, axis=0)


def chain_total_momentum(x: np.ndarray, n: int) -> np.ndarray:
    """Total momentum ``sum p_i`` of a state (or state trajectory)."""
    return np.sum(np.asarray(x)[:n], axis=0)


def scipy_chain_simulate(
    n: int,
    t_end: float = 10.0,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    jac: str | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Simulate the benchmark chain with ``solve_ivp(method="BDF")``.

    Output on ``t_eval = np.linspace(0, t_end, 1001)`` (10 ms spacing for
    ``t_end = 10``).  Returns ``(t, x, wall_seconds)`` with ``x`` of shape
    ``(2n-1, 1001)``; ``wall_seconds`` times only the ``solve_ivp`` call.

    ``jac=None`` (default, the baseline): no Jacobian, SciPy uses finite
    differences.  ``jac="analytic"``: pass :func:`chain_jacobian`
    (a non-default variant, report it separately).
    """
    f = chain_rhs_numpy(n)
    x0 = chain_x0(n)
    t_eval = np.linspace(0.0, t_end, 1001)
    kwargs = {}
    if jac == "analytic":
        kwargs["jac"] = chain_jacobian(n)
    elif jac is not None:
        raise ValueError(f"unknown jac option {jac!r}")
    t0 = time.perf_counter()
    sol = solve_ivp(
        f, (0.0, t_end), x0, method="BDF", t_eval=t_eval, rtol=rtol, atol=atol, **kwargs
    )
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol.t, sol.y, wall


# --------------------------------------------------------------------------
# BondGraphTools baseline
# --------------------------------------------------------------------------


def _import_bgt():
    """Import BondGraphTools, or raise RuntimeError with the reason."""
    try:
        # BGT prints "scikit.odes not found" on import; keep output clean.
        with contextlib.redirect_stdout(io.StringIO()):
            import BondGraphTools as bgt  # noqa: N813
    except Exception as exc:  # ImportError or an incompatibility at import
        raise RuntimeError(
            "BondGraphTools is unavailable "
            f"({type(exc).__name__}: {exc}); install it with "
            "`pip install BondGraphTools==0.4.6` (extra `bench`)"
        ) from exc
    return bgt


def build_bgt_chain(n: int, m: float = MASS, k: float = STIFFNESS, c: float = DAMPING):
    """Build the benchmark chain as a BondGraphTools ``BondGraph``.

    Bond graph: one 1-junction per mass (common velocity) with an ``I``
    (``L = m``); the effort source ``Se`` (force, left as control variable
    ``u_0``) on the first mass junction; between consecutive mass junctions a
    0-junction (common force) whose third bond goes to a 1-junction (common
    relative velocity) carrying the spring ``C`` (``C = 1/k``) and the damper
    ``R`` (``r = c``).  State order: ``x_0..x_{n-1}`` = momenta,
    ``x_n..x_{2n-2}`` = spring compressions.
    """
    bgt = _import_bgt()
    model = bgt.new(name="chain")
    mass_junctions = []
    for i in range(n):
        inertia = bgt.new("I", name=f"I{i}", value=m)
        junction = bgt.new("1", name=f"v{i}")
        bgt.add(model, inertia, junction)
        bgt.connect(junction, inertia)
        mass_junctions.append(junction)
    source = bgt.new("Se", name="F")
    bgt.add(model, source)
    bgt.connect(source, mass_junctions[0])
    for j in range(n - 1):
        force_node = bgt.new("0", name=f"s{j}")
        rel_vel = bgt.new("1", name=f"dv{j}")
        spring = bgt.new("C", name=f"C{j}", value=1.0 / k)
        damper = bgt.new("R", name=f"R{j}", value=c)
        bgt.add(model, force_node, rel_vel, spring, damper)
        bgt.connect(mass_junctions[j], force_node)
        bgt.connect(force_node, mass_junctions[j + 1])
        bgt.connect(force_node, rel_vel)
        bgt.connect(rel_vel, spring)
        bgt.connect(rel_vel, damper)
    return model


def bgt_chain_equation_time(n: int, return_relations: bool = False):
    """Time BondGraphTools building the chain and deriving its equations.

    Times ``build_bgt_chain(n)`` plus ``model.constitutive_relations`` (the
    BGT 0.4.6 equation-derivation call: a list of SymPy expressions
    ``dx_i - f_i(x, u) = 0``).  Returns ``(seconds, number_of_states)``, or
    ``(seconds, number_of_states, relations)`` if ``return_relations``.

    Raises ``RuntimeError`` if BondGraphTools is unavailable/incompatible or
    if the derived model does not have ``2n - 1`` states.
    """
    _import_bgt()  # import cost excluded from the timing
    t0 = time.perf_counter()
    try:
        model = build_bgt_chain(n)
        relations = model.constitutive_relations
    except Exception as exc:
        raise RuntimeError(
            f"BondGraphTools failed to derive the chain equations "
            f"({type(exc).__name__}: {exc}); a SymPy incompatibility is the "
            "likely cause"
        ) from exc
    seconds = time.perf_counter() - t0
    n_states = len(model.state_vars)
    n_ode = sum(1 for r in relations if any(str(s).startswith("dx_") for s in r.free_symbols))
    if n_states != 2 * n - 1 or n_ode != 2 * n - 1:
        raise RuntimeError(
            f"BondGraphTools chain has {n_states} states / {n_ode} state "
            f"equations, expected {2 * n - 1}"
        )
    if return_relations:
        return seconds, n_states, relations
    return seconds, n_states


# --------------------------------------------------------------------------
# Self-check / quick benchmark
# --------------------------------------------------------------------------


def _main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--repeats", type=int, default=3, help="scipy repeats (median)")
    parser.add_argument(
        "--warmup", type=int, default=1, help="untimed scipy runs before measuring"
    )
    parser.add_argument(
        "--skip-bgt-over",
        type=int,
        default=None,
        metavar="N",
        help="skip BondGraphTools for chains with more than N masses",
    )
    parser.add_argument("--skip-bgt", action="store_true", help="skip BondGraphTools entirely")
    args = parser.parse_args(argv)

    print(f"{'n':>4} {'states':>6} {'scipy BDF median [s]':>21} {'runs':>26} {'BGT eqs [s]':>12}")
    for n in args.sizes:
        for _ in range(args.warmup):
            scipy_chain_simulate(n)
        walls = [scipy_chain_simulate(n)[2] for _ in range(args.repeats)]
        med = statistics.median(walls)
        runs = ", ".join(f"{w:.3f}" for w in walls)
        if args.skip_bgt or (args.skip_bgt_over is not None and n > args.skip_bgt_over):
            bgt_txt = "skipped"
        else:
            try:
                sec, n_states = bgt_chain_equation_time(n)
                bgt_txt = f"{sec:.2f}"
            except RuntimeError as exc:
                bgt_txt = f"error: {exc}"
        print(f"{n:>4} {2 * n - 1:>6} {med:>21.4f} {runs:>26} {bgt_txt:>12}", flush=True)


if __name__ == "__main__":
    _main()
