"""The task parameters chosen by the task: the minimiser of its cost over (kp, kv, c).

The reflex gains (kp, kv) are continuous, bounded by `TaskOptions` (without a reflex delay
the position task's optimal gains grow without bound: the bound then holds them, and says
so). The co-contraction c is chosen on a stated grid, since each value of c needs the
posture re-solved (a few seconds); at every grid value the gains are optimised by bounded
L-BFGS-B on the scaled gains z = (kp / kp_max, kv / kv_max) in [0, 1]^2, with the exact
gradient (`TaskOptions.gradient = "exact"`: the adjoint Lyapunov equation of
`analysis.tasks.gradient`, `TaskPilot.cost_and_gradient`) both in the search and at the
optimum's check; `"differences"` takes forward differences of step `TaskOptions.fd_step`
in z in the search and central ones (one-sided at a bound) at the check, the former
method. A gain pair whose equilibrium is unstable costs `UNSTABLE_COST` (gradient 0).

The optimum's check (`stationarity`): for each scaled gain, |dJ/dz| <= `gtol` inside the
bounds, or the gradient pointing out of the box at a bound (dJ/dz >= -gtol at the lower,
<= gtol at the upper bound); for c, the optimum is either inside the grid with both
neighbours costlier or at an end with the neighbour costlier.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pilotbdft.analysis.linear.pilot import UnstableEquilibrium

__all__ = ["TASKS", "TaskOptions", "optimize_task", "stationarity", "gradient"]

TASKS = ("position", "force", "relax")
# dimensionless: the cost of a (kp, kv) whose equilibrium is unstable (a delayed reflex with
# high gains), ~1000 times the reference pilot's; the search backs off from it
UNSTABLE_COST = 1e3
GRADIENTS = ("exact", "differences")
_RULE = {"exact": "exact gradient (adjoint Lyapunov equation)",
         "differences": "central differences, step {step:g}"}


@dataclass(frozen=True)
class TaskOptions:
    """How the task parameters are searched.

    Parameters
    ----------
    kp_max : float
        Upper bound of kp (lower bound 0). Assumption: 10, eight times the chapter's largest
        kp (1.25): a bound the position task reaches without a reflex delay.
    kv_max : float
        Upper bound of kv (lower bound 0). Assumption: 2.
    c_grid : tuple of float
        The co-contraction values searched (activation, each the lower bound of every
        muscle); the first is the tonic floor `cost.C_MIN`.
    gradient : {"exact", "differences"}
        How dJ/dz is computed: the adjoint Lyapunov equation, or finite differences.
    fd_step : float
        Difference step in the scaled gains (dimensionless; "differences" only).
    gtol : float
        Largest |dJ/dz| accepted as stationary (dimensionless cost per unit z).
    maxiter : int
        L-BFGS-B iterations per grid value.
    gain_groups : bool
        One (kp, kv) pair per muscle group of pilotbdft/pilot/data/muscle_groups.toml
        (`groups.GroupedTaskPilot`; the linear pilot only) instead of one global pair.
    alpha_grid : tuple of float
        The alpha values searched (factor on the passive stiffness and damping of
        `params.alpha_joints`; each needs the posture re-solved, so a grid as for c).
        Empty: alpha stays at `CostOptions.alpha`.
    start : tuple of float
        Start of the scaled gains.

    Examples
    --------
    >>> TaskOptions().kp_max
    10.0
    """
    kp_max: float = 10.0
    kv_max: float = 2.0
    c_grid: tuple = (0.005, 0.015)
    gradient: str = "exact"
    fd_step: float = 1e-4
    gtol: float = 1e-3
    maxiter: int = 60
    start: tuple = (0.2, 0.2)
    gain_groups: bool = False
    alpha_grid: tuple = ()

    def __post_init__(self):
        if self.gradient not in GRADIENTS:
            raise ValueError(f"gradient must be one of {list(GRADIENTS)}, got {self.gradient!r}")
        alphas = [float(a) for a in self.alpha_grid]
        if not all(0 < a < np.inf for a in alphas) or len(set(alphas)) != len(alphas):
            raise ValueError(f"alpha_grid: distinct finite values > 0, got {self.alpha_grid!r}")

    def to_dict(self) -> dict:
        """Plain-JSON form.

        Returns
        -------
        dict
            The fields.

        Examples
        --------
        >>> TaskOptions().to_dict()["c_grid"]
        [0.005, 0.015]
        """
        d = asdict(self)
        return {**d, "c_grid": list(d["c_grid"]), "start": list(d["start"]),
                "alpha_grid": list(d["alpha_grid"])}


def _scale(o, names=("kp", "kv")):
    return np.array([o.kp_max if n.startswith("kp") else o.kv_max for n in names])


def _grid_where(k, n):
    return ("only grid value" if n == 1 else "at lower end of the grid" if k == 0
            else "at upper end of the grid" if k == n - 1 else "inside the grid")


def gradient(fun, z, step, lower=0.0, upper=1.0, central=True) -> np.ndarray:
    """dfun/dz by central differences (one-sided where a step would leave [lower, upper]).

    Parameters
    ----------
    fun : callable
        z -> float.
    z : ndarray
        The point.
    step : float
        Difference step.
    lower, upper : float
        The box.
    central : bool
        False: forward differences (backward at the upper bound), half the evaluations.

    Returns
    -------
    ndarray
        The gradient.

    Examples
    --------
    >>> g = gradient(lambda z: float(z @ z), np.array([0.5, 0.0]), 1e-4)
    >>> [round(float(v), 6) for v in g]   # one-sided at the lower bound: z + step
    [1.0, 0.0001]
    """
    z = np.asarray(z, float)
    g = np.empty_like(z)
    f0 = None
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = step
        if z[i] - step < lower or (not central and z[i] + step <= upper):
            f0 = fun(z) if f0 is None else f0
            g[i] = (fun(z + e) - f0) / step
        elif z[i] + step > upper:
            f0 = fun(z) if f0 is None else f0
            g[i] = (f0 - fun(z - e)) / step
        else:
            g[i] = (fun(z + e) - fun(z - e)) / (2 * step)
    return g


def stationarity(z, g, gtol, lower=0.0, upper=1.0) -> list:
    """Per variable: "interior", "at lower bound" or "at upper bound", and whether the KKT
    condition holds there within gtol.

    Parameters
    ----------
    z, g : array_like
        The point and the gradient there.
    gtol : float
        Tolerance on the gradient.
    lower, upper : float
        The box.

    Returns
    -------
    list of dict
        {"where", "gradient", "holds"} per variable.

    Examples
    --------
    >>> [s["holds"] for s in stationarity([0.0, 0.5, 1.0], [0.2, 1e-5, -0.3], 1e-3)]
    [True, True, True]
    """
    out = []
    for zi, gi in zip(np.asarray(z, float), np.asarray(g, float)):
        if zi <= lower + 1e-9:
            where, ok = "at lower bound", gi >= -gtol
        elif zi >= upper - 1e-9:
            where, ok = "at upper bound", gi <= gtol
        else:
            where, ok = "interior", abs(gi) <= gtol
        out.append({"where": where, "gradient": float(gi), "holds": bool(ok)})
    return out


def _inner(tp, task, c, o, weight, progress):
    from scipy.optimize import minimize
    names = getattr(tp, "gain_names", ["kp", "kv"])
    scale = _scale(o, names)
    memo = {}

    def evaluate(z, with_gradient):
        z = np.clip(np.asarray(z, float), 0.0, 1.0)
        key = (tuple(np.round(z, 14)), with_gradient)
        if not with_gradient and (key[0], True) in memo:
            return memo[(key[0], True)]
        if key not in memo:
            theta = (*(z * scale), c)
            try:
                if with_gradient:
                    J, g = tp.cost_and_gradient(task, theta, weight)
                    memo[key] = (J, g * scale)   # dJ/dz = dJ/dk * k_max
                else:
                    memo[key] = (tp.cost(task, theta, weight), None)
            except UnstableEquilibrium:
                memo[key] = (UNSTABLE_COST, np.zeros(len(names)))
            if progress:
                progress(len(memo))
        return memo[key]

    J = lambda z: evaluate(z, False)[0]
    if o.gradient == "exact":
        fg = lambda z: evaluate(z, True)
        final = lambda z: evaluate(z, True)[1]
    else:   # forward differences in the search; central ones for the final check
        fg = lambda z: (J(z), gradient(J, z, o.fd_step, central=False))
        final = lambda z: gradient(J, z, o.fd_step)
    start = (np.zeros(len(names)) if task == "relax"
             else np.array([o.start[0] if n.startswith("kp") else o.start[1] for n in names]))
    sol = minimize(fg, start, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(names),
                   options={"maxiter": o.maxiter, "ftol": 1e-12, "gtol": 1e-7})
    z = np.clip(sol.x, 0.0, 1.0)
    z[z < 1e-6], z[z > 1 - 1e-6] = 0.0, 1.0   # L-BFGS-B stops within round-off of a bound
    return z, J(z), final(z), len(memo)


def _parameters(tp, names, gains, c):
    """The plain-JSON parameters: kp and kv (for per-group gains, their means over the
    muscles), every gain by name, c, alpha, a0 and theta."""
    G = len(names) // 2
    if G == 1:
        kp, kv = gains
    else:
        M = tp.membership
        kp, kv = (float(np.mean(M @ np.asarray(gains[k * G:(k + 1) * G]))) for k in (0, 1))
    return {"kp": float(kp), "kv": float(kv), "c": float(c),
            "a0": [float(a) for a in tp.node(c)["a0"]], "alpha": float(tp.options.alpha),
            "gains": {n: float(v) for n, v in zip(names, gains)},
            "theta": [float(v) for v in gains] + [float(c)]}


def optimize_task(tp, task: str, options: TaskOptions | None = None, weight=None,
                  progress=None) -> dict:
    """The task parameters minimising the task's cost, and how the optimum was checked.

    Parameters
    ----------
    tp : TaskPilot or dict
        The linear pilot as a function of theta, or alpha -> such a pilot (the alpha grid;
        all with one reference).
    task : {"position", "force", "relax"}
        The task.
    options : TaskOptions, optional
        Bounds, grid and tolerances.
    weight : float, optional
        The effort weight (default: that of the pilot).
    progress : callable, optional
        Called with the number of evaluations at each new one.

    Returns
    -------
    dict
        Plain JSON: "parameters" (kp, kv, c, alpha, a0, every gain by name, and theta),
        "cost", the cost terms at the optimum, "stationarity" (per gain, for c and for
        alpha) and "grid" (the best cost at each alpha and c).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> from pilotbdft.analysis.tasks.cost import TaskPilot
    >>> tp = TaskPilot(build_pilot_model())
    >>> res = optimize_task(tp, "relax", TaskOptions(c_grid=(0.005,), maxiter=5))
    >>> res["parameters"]["kp"], res["parameters"]["kv"]
    (0.0, 0.0)
    """
    from pilotbdft.analysis.tasks.cost import _error_key
    _error_key(task)   # an unknown task is refused before any work
    o = TaskOptions() if options is None else options
    pilots = tp if isinstance(tp, dict) else {float(tp.options.alpha): tp}
    alphas = sorted(pilots)
    first = pilots[alphas[0]]
    names = getattr(first, "gain_names", ["kp", "kv"])
    w = first._weight(weight)
    grid = []
    for a in alphas:
        for c in o.c_grid:
            z, J, g, n = _inner(pilots[a], task, float(c), o, w, progress)
            grid.append({"alpha": a, "c": float(c), "z": z, "cost": float(J), "gradient": g,
                         "evaluations": n})
    costs = np.array([r["cost"] for r in grid]).reshape(len(alphas), len(o.c_grid))
    i, j = np.unravel_index(int(np.argmin(costs)), costs.shape)
    best = grid[i * len(o.c_grid) + j]
    c_ok = all(costs[i, jj] >= costs[i, j] for jj in (j - 1, j + 1) if 0 <= jj < costs.shape[1])
    a_ok = all(costs[ii, j] >= costs[i, j] for ii in (i - 1, i + 1) if 0 <= ii < costs.shape[0])
    best_tp = pilots[best["alpha"]]
    gains = (best["z"] * _scale(o, names)).tolist()
    c = best["c"]
    stat = stationarity(best["z"], best["gradient"], o.gtol)
    return {"parameters": _parameters(best_tp, names, gains, c),
            "cost": best["cost"], "effort_weight": w,
            "terms": best_tp.terms((*gains, c)),
            "stationarity": {**dict(zip(names, stat)),
                             "c": {"where": _grid_where(j, costs.shape[1]), "holds": bool(c_ok)},
                             "alpha": {"where": _grid_where(i, costs.shape[0]),
                                       "holds": bool(a_ok)},
                             "gradient_rule": f"{_RULE[o.gradient].format(step=o.fd_step)} in "
                                              f"z = (kp/{o.kp_max:g}, kv/{o.kv_max:g}); "
                                              f"|dJ/dz| <= {o.gtol:g} inside, outward at a bound"},
            "grid": [{"alpha": r["alpha"], "c": r["c"], "cost": r["cost"],
                      **{n: float(v) for n, v in zip(names, r["z"] * _scale(o, names))},
                      "evaluations": r["evaluations"]} for r in grid]}
