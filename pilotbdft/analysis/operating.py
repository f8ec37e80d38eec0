"""The operating point: the static equilibrium the pilot holds, and the reflex lengths.

With the reflex measured about the operating point (the default reading of eq. 57),
x = (l - l_op)/l_norm and l_op = l(x_eq): the stretch is zero at the equilibrium, so there
a = clip(a0) = a0 whatever kp and kv, and the equilibrium is that of the model with the
reflex switched off. The two depend on each other only through that identity, which makes
the joint solve exact: solve the equilibrium of the kp = kv = 0 model (Gauss-Newton on the
configuration manifold, `analysis.equilibrium`), read the muscle lengths, and set them as
`l_op`. The equilibrium then holds for every kp, kv (checked by `OperatingPoint.rate`).

`lengths_sensitivity` gives dl_op/da0 by the implicit-function theorem on the 7 x 7 force
balance (and `equilibrium_sensitivity` dx_eq/dp on the full state), so gradients of anything
evaluated at (or started from) the operating point can include the dependence of l_op on a0
(used by the gradient optimiser).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from pilotbdft.analysis.equilibrium import (_cache, configuration_sensitivity, on_manifold, settle,
                                            static_equilibrium)
from pilotbdft.pilot.configuration import configuration_of


def _rates(eq, name="rate"):
    """The state rates at rest (t = 0, no input) ("rate") or their Jacobians in x and p
    ("jac"), built once per model, each when first asked for."""
    cache = _cache(eq)
    if ("operating", name) not in cache:
        xdot = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), ca.SX.zeros(1 + eq.u.numel()))
        cache["operating", name] = (
            ca.Function("rate", [eq.x, eq.p], [xdot]) if name == "rate" else
            ca.Function("dfdx", [eq.x, eq.p], [ca.jacobian(xdot, eq.x), ca.jacobian(xdot, eq.p)]))
    return cache["operating", name]


def equilibrium(pm, p, x0, tol=1e-6):
    """Static equilibrium of `pm` for p near x0 (which sets the conserved quantities):
    Gauss-Newton on the configuration manifold when the model has one (to round-off, a few
    steps from a nearby start), else a free response (`settle`); returns (x, z or None).
    A Newton search that stalls from a poor start is restarted from the settled state."""
    eq = pm.equations()
    if not on_manifold(pm):
        return settle(eq, p, x0, tol=tol)[0], None
    z, x, rate = static_equilibrium(pm, p, configuration_of(pm, x0))
    if not rate < tol:
        z, x, rate = static_equilibrium(pm, p, configuration_of(pm, settle(eq, p, x0, tol=tol)[0]))
    return x, z

__all__ = ["OperatingPoint", "operating_point", "equilibrium_sensitivity", "activations_at",
           "reflex_params", "reflex_point", "stored_operating_point", "complete_params",
           "lengths_sensitivity"]


@dataclass
class OperatingPoint:
    """The static equilibrium the pilot holds (built by `operating_point`).

    Parameters
    ----------
    x : ndarray
        Equilibrium state vector.
    p : ndarray
        Full parameter vector (l_op filled in as the reflex reading requires).
    l_op : ndarray
        Muscle lengths at the equilibrium (m).
    activations : ndarray
        Muscle activations there.
    rate : float
        Largest state rate left (convergence of the solve).
    reading : str
        The reflex reading the point was solved for.
    z : ndarray or None
        Configuration coordinates (None off the configuration manifold).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> op = operating_point(pm, pm.equations().param_vector({"a0": [0.05] * 16}))
    >>> op.rate < 1e-6
    True
    """
    x: np.ndarray
    p: np.ndarray
    l_op: np.ndarray
    activations: np.ndarray
    rate: float
    reading: str
    z: np.ndarray | None = None

    @property
    def share_active(self) -> float:
        """Share of muscles with 0 < a < 1 (not clipped) at the operating point."""
        a = self.activations
        return float(np.mean((a > 1e-9) & (a < 1 - 1e-9))) if a.size else float("nan")


def _with(eq, p, **values):
    p = np.array(p, float)
    for k, v in values.items():
        if k in eq.param_slices:
            p[eq.param_slices[k]] = v
    return p


def activations_at(pm, x, p) -> np.ndarray:
    """Activation of every muscle (the `*.a` outputs) at state x, parameters p."""
    if not pm.muscles:
        return np.zeros(0)
    eq, cache = pm.equations(), _cache(pm.equations())
    if "activations" not in cache:
        expr = ca.vertcat(*[eq.outputs[f"{mu['name']}.a"] for mu in pm.muscles])
        cache["activations"] = ca.Function("a", [eq.t, eq.x, eq.u, eq.p], [expr])
    return np.array(cache["activations"](0.0, x, np.zeros(eq.u.numel()), p)).ravel()


def operating_point(pm, p, x_start=None, tol=1e-6) -> OperatingPoint:
    """Equilibrium and reflex lengths of `pm` for the parameter vector p, by Newton on the
    static equations (any l_op in p is replaced for the operating-point reading).

    Parameters
    ----------
    pm : PilotModel
        The model.
    p : ndarray
        Parameter vector.
    x_start : ndarray, optional
        Start of the search; sets the conserved quantities (default: the reference posture
        at stick angle 0; a previous equilibrium is a good start).
    tol : float
        Largest state rate accepted before the free-response fallback.

    Returns
    -------
    OperatingPoint
        The equilibrium, the completed parameter vector and the muscle state there.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> op = operating_point(pm, pm.equations().param_vector({"a0": [0.05] * 16}))
    >>> op.activations.shape
    (16,)
    """
    eq = pm.equations()
    x0 = eq.state_vector(pm.initial_state(0.0)) if x_start is None else np.asarray(x_start, float)
    reading = pm.reflex_reference if pm.muscles else "none"
    if reading == "operating_point":
        x, z = equilibrium(pm, _with(eq, p, kp=0.0, kv=0.0), x0, tol)
        p = _with(eq, p, l_op=pm.muscle_lengths(x))
    else:
        p = np.array(p, float)
        x, z = equilibrium(pm, p, x0, tol)
    rate = float(np.max(np.abs(np.array(_rates(eq)(x, p)))))
    lengths = pm.muscle_lengths(x) if pm.muscles else np.zeros(0)
    return OperatingPoint(x, p, lengths, activations_at(pm, x, p), rate, reading, z)


def lengths_sensitivity(pm, op: OperatingPoint, param: str = "a0") -> np.ndarray:
    """dl_op/dp[param] (m per unit) at an operating point on the configuration manifold:
    l(x(z, p)) with dz/dp from the implicit-function theorem on the 7 x 7 force balance
    (`equilibrium.configuration_sensitivity`) at the reflex-off parameters whose
    equilibrium the operating point is."""
    eq, cache = pm.equations(), _cache(pm.equations())
    if "lengths" not in cache:
        from pilotbdft.pilot.configuration import CONFIG_SIZE, state_map
        z = ca.SX.sym("z", CONFIG_SIZE)
        x = state_map(pm)(z, eq.p)
        lengths = ca.vertcat(*[ca.norm_2(x[eq.state_slices[mu["PE"].name]]) for mu in pm.muscles])
        cache["lengths"] = ca.Function("dl", [z, eq.p], [ca.jacobian(lengths, z),
                                                         ca.jacobian(lengths, eq.p)])
    p0 = _with(eq, op.p, kp=0.0, kv=0.0)
    Lz, Lp = (np.array(v) for v in cache["lengths"](op.z, p0))
    return Lz @ configuration_sensitivity(pm, op.z, p0, param) + Lp[:, eq.param_slices[param]]


def reflex_params(pm, p, x_start=None) -> np.ndarray:
    """p with l_op at the operating point when the model's reading asks for it (else p
    unchanged): the hook every consumer that builds a parameter vector calls. `x_start` as
    in `operating_point` (another pilot's pose when p holds its symbolic quantities)."""
    return reflex_point(pm, p, x_start)[0]


def reflex_point(pm, p, x_start=None, reuse=False) -> tuple:
    """`reflex_params` with the operating point it solved, if it solved one.

    Parameters
    ----------
    pm : PilotModel
        The model.
    p : ndarray
        Parameter vector.
    x_start : ndarray, optional
        Start of the search, as in `operating_point`.
    reuse : bool
        Keep the point from the reference pose (`x_start` None) in the cache folder, and
        take it from there when kept (`stored_operating_point`).

    Returns
    -------
    tuple
        (p with l_op as the reading requires, the `OperatingPoint` or None when the
        reading needs none: its x is then the static equilibrium of that p).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> p, op = reflex_point(pm, pm.equations().param_vector({"a0": [0.05] * 16, "kp": 1.0}))
    >>> bool(op.rate < 1e-6), bool((p == op.p).all())
    (True, True)
    """
    if not pm.muscles or pm.reflex_reference != "operating_point":
        return np.asarray(p, float), None
    op = (stored_operating_point(pm, p) if reuse and x_start is None
          else operating_point(pm, p, x_start))
    return op.p, op


_KEPT = ("x", "p", "l_op", "activations", "rate", "reading", "z")


def _stored_key(pm, p, tol) -> str:
    """What decides the operating point from the reference pose: the rate equations (their
    serialized form, every number in them), p, tol, the reading, the data (which also set
    the pose) and the source of the code that solves it and builds the pose."""
    import hashlib
    import json
    from pilotbdft._code import source_hash
    h = hashlib.sha256(_rates(pm.equations()).serialize().encode())
    h.update(np.ascontiguousarray(p, float).tobytes())
    h.update(json.dumps([tol, pm.reflex_reference, pm.params.to_dict(),
                         source_hash(__name__), source_hash("pilotbdft.pilot.assembly")],
                        sort_keys=True, default=repr).encode())
    return h.hexdigest()


def stored_operating_point(pm, p, tol=1e-6) -> OperatingPoint:
    """`operating_point` from the reference pose, kept between processes (`io.kept`): in the
    cache folder ``operating``, one file per key of everything that decides it
    (`_stored_key`); a kept point is used only if its rates are still below tol. Saves a
    cold process the pose (SLSQP, with scipy.optimize's import) and the Newton solve:
    ~0.7 s (benchmarks/cold_process.py).

    Parameters
    ----------
    pm : PilotModel
        The model.
    p : ndarray
        Parameter vector.
    tol : float
        As in `operating_point`.

    Returns
    -------
    OperatingPoint
        The point `operating_point(pm, p, tol=tol)` gives (the same bits when kept).

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> p = pm.equations().param_vector({"a0": [0.05] * 16})
    >>> bool((stored_operating_point(pm, p).x == operating_point(pm, p).x).all())
    True
    """
    from pilotbdft.io.kept import kept_arrays
    rates = _rates(pm.equations())

    def solved():
        op = operating_point(pm, p, tol=tol)
        return {k: np.zeros(0) if k == "z" and op.z is None else getattr(op, k) for k in _KEPT}

    def still_at_rest(kept):   # rates below tol at the kept point
        return float(np.max(np.abs(np.array(rates(kept["x"], kept["p"]))))) < tol
    kept = kept_arrays("operating", "point", _stored_key(pm, p, tol), solved, accept=still_at_rest)
    return OperatingPoint(kept["x"], kept["p"], kept["l_op"], kept["activations"],
                          float(kept["rate"]), str(kept["reading"]),
                          kept["z"] if kept["z"].size else None)


def complete_params(pm, values: dict, x_start=None) -> tuple:
    """Parameter vector for `values` (alpha, kp, kv, a0, ...) with l_op set as the reading
    requires, and the equilibrium: returns (p, x_eq)."""
    op = operating_point(pm, pm.equations().param_vector(values), x_start)
    return op.p, op.x


def equilibrium_sensitivity(eq, x, p, param: str, rcond=1e-9) -> np.ndarray:
    """dx_eq/dp[param] at an equilibrium (x, p), by the implicit-function theorem.

    The model's state is redundant (muscle vectors, positions and quaternions integrate
    velocities that the attitudes already fix), so A = df/dx is singular. Along the free
    motion every conserved quantity c(x) keeps its value, and their gradients span the left
    null space N of A (N^T A = 0). The equilibrium moves so that f stays zero and no
    conserved quantity changes: [A; N^T] dx = [-df/dp; 0], solved in least squares (the
    remaining freedom, e.g. the work integrals, which nothing depends on, gets the
    minimum-norm value)."""
    import scipy.linalg
    sl = eq.param_slices[param]
    A, Bp = (np.array(M) for M in _rates(eq, "jac")(x, p))
    N = scipy.linalg.null_space(A.T, rcond=rcond)
    M = np.vstack([A, N.T])
    rhs = np.vstack([-Bp[:, sl], np.zeros((N.shape[1], sl.stop - sl.start))])
    return scipy.linalg.lstsq(M, rhs, lapack_driver="gelsy")[0]
