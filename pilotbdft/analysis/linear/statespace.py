"""The linearised pilot as a python-control state-space model, and its reductions.

At the static equilibrium of a setting the generated equations x' = f(x, u, p), y = g(x, u, p)
are linearised with CasADi's exact Jacobians (A = f_x, B = f_u, C = g_x, D = g_u), with the
reflex clip's kinks decided by the rule of `linear_pilot`:

* inputs: the airframe acceleration along the lateral (airframe z, right), vertical (y, up)
  and longitudinal (x, forward) axes, m/s^2, and the external force at the stick's grip
  (input `grip_force`, airframe axes, N), for coupling to a vehicle or a force-feel system;
* outputs: the stick angle (rad, positive = grip to the right), the force of the forearm on
  hand + stick at the wrist (N, airframe axes) and the joints' small-angle rotation vectors
  (rad, parent axes).

The model's states include kinematically redundant coordinates (positions, the fourth
quaternion component, muscle path vectors, muscle work), which linearise into a large
neutral subspace (eigenvalues ~0) that the inputs do not excite. `reduce(..., "minimal")`
splits it off through an ordered real Schur form and a Sylvester decoupling and checks, on a
frequency grid, that dropping it leaves the frequency response unchanged. `"balanced"` then
applies square-root balanced truncation (H-infinity error bound 2 sum of the discarded Hankel
singular values, in the units of the selected channels); `"modal"` keeps the modes below a
frequency and residualises the rest (DC gain kept; the error is measured, not bounded).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from pilotbdft.vehicle.ssfile import load_statespace, save_statespace

__all__ = ["INPUTS", "Reduction", "linearize_pilot", "pilot_io", "reduce", "freqresp",
           "save_statespace", "load_statespace"]

# (name, model input, component, unit); airframe axes: x forward, y up, z right
INPUTS = [("accel_lateral", "airframe_accel", 2, "m/s^2"),
          ("accel_vertical", "airframe_accel", 1, "m/s^2"),
          ("accel_longitudinal", "airframe_accel", 0, "m/s^2"),
          ("grip_force_lateral", "grip_force", 2, "N"),
          ("grip_force_vertical", "grip_force", 1, "N"),
          ("grip_force_longitudinal", "grip_force", 0, "N")]
_AXES = ("longitudinal", "vertical", "lateral")   # airframe x, y, z


@dataclass
class Reduction:
    """How a state-space model was reduced, and how far its response may be off."""
    method: str
    full_order: int
    order: int
    error_bound: float = float("nan")      # a-priori H-inf bound (balanced truncation)
    error_measured: float = float("nan")   # max |H - H_r| on the check grid
    check_band_hz: tuple = (0.05, 50.0)
    hankel_singular_values: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain-JSON form."""
        return asdict(self)


def pilot_io(pm):
    """Output names, units and the model outputs they read: list of (name, key, index, unit)."""
    outs = [("stick_angle", pm.stick_state + ".q", 0, "rad")]
    if pm.with_pilot:
        outs += [(f"grip_force_{ax}", "grip.force", k, "N") for k, ax in enumerate(_AXES)]
        for j in ("shoulder", "elbow", "wrist"):
            outs += [(f"{j}_rotation_{c}", f"{j}.rotation", k, "rad") for k, c in enumerate("xyz")]
    return outs


def _state_names(eq):
    names = []
    for s in eq.state_names:
        sl = eq.state_slices[s]
        n = sl.stop - sl.start
        names += [s] if n == 1 else [f"{s}[{k}]" for k in range(n)]
    return names


def linearize_pilot(pm, pvec, reduce_to=None, order=None, max_hz=None, inputs=None,
                    outputs=None, lp=None) -> control.StateSpace:
    """The linear pilot (`linear_pilot`: static equilibrium by Newton, kink rule, stability
    checked) as a python-control state-space model.

    Parameters
    ----------
    pm : PilotModel
        The pilot model.
    pvec : ndarray
        Parameter vector of the setting (l_op is filled in as the reading requires).
    reduce_to : {None, "minimal", "balanced", "modal"}
        None keeps all generated states; "minimal" drops the neutral redundant coordinates;
        "balanced" keeps `order` states (default: Hankel values above 1e-9 of the
        largest); "modal" keeps the modes below `max_hz`.
    order : int, optional
        States kept by balanced truncation.
    max_hz : float, optional
        Highest mode kept by modal reduction (Hz).
    inputs, outputs : list of str, optional
        Channels to keep (default all, see `INPUTS` and `pilot_io`).
    lp : LinearPilot, optional
        The linear pilot of `pvec` if already built.

    Returns
    -------
    control.StateSpace
        With `.units`, `.linear_pilot` and, when reduced, `.reduction`.

    Examples
    --------
    >>> from pilotbdft.pilot.assembly import build_pilot_model
    >>> pm = build_pilot_model()
    >>> p = pm.equations().param_vector({"kp": 0.5, "a0": [0.05] * 16})
    >>> sys = linearize_pilot(pm, p, reduce_to="minimal", outputs=["stick_angle"])
    >>> sys.output_labels
    ['stick_angle']
    """
    from pilotbdft.analysis.linear.pilot import linear_pilot
    eq = pm.equations()
    lp = linear_pilot(pm, pvec) if lp is None else lp
    u0 = np.zeros(eq.u.numel())
    outs = pilot_io(pm)
    keys = sorted({k for _, k, _, _ in outs})
    J = _output_jacobians(eq, keys)
    A, Bu = lp.jacobians(u0)
    Cx, Du = lp.mean(lambda x, p: J(x, u0, p))
    offset, pos = {}, 0
    for k in keys:
        offset[k] = pos
        pos += int(eq.outputs[k].numel())
    rows = [offset[k] + i for _, k, i, _ in outs]
    cols = [eq.input_slices[m].start + i for _, m, i, _ in INPUTS if m in eq.input_slices]
    in_names = [n for n, m, _, _ in INPUTS if m in eq.input_slices]
    B, C, D = Bu[:, cols], Cx[rows], Du[np.ix_(rows, cols)]
    sys = control.ss(A, B, C, D, states=_state_names(eq), inputs=in_names,
                     outputs=[o[0] for o in outs], name="pilot")
    if inputs is not None or outputs is not None:
        sys = _select(sys, inputs, outputs)
    units = {**{n: u for n, _, _, u in INPUTS}, **{n: u for n, _, _, u in outs}}
    if reduce_to is not None:
        sys, info = reduce(sys, reduce_to, order=order, max_hz=max_hz)
        sys.reduction = info
    sys.units, sys.linear_pilot = units, lp
    return sys


def _output_jacobians(eq, keys):
    """(x, u, p) -> (dy/dx, dy/du) of the named model outputs, built once per model."""
    import casadi as ca
    from pilotbdft.bondgraph.memo import memo

    def make():
        y = ca.vertcat(*[ca.reshape(eq.outputs[k], -1, 1) for k in keys])
        return ca.Function("Jy", [eq.x, eq.u, eq.p], [ca.jacobian(y, eq.x), ca.jacobian(y, eq.u)])
    return memo(eq, ("output_jacobians", tuple(keys)), make)


def _select(sys, inputs, outputs):
    ins = list(sys.input_labels) if inputs is None else list(inputs)
    outs = list(sys.output_labels) if outputs is None else list(outputs)
    for n in ins + outs:
        if n not in sys.input_labels + sys.output_labels:
            raise ValueError(f"unknown channel {n!r} (inputs: {sys.input_labels}, "
                             f"outputs: {sys.output_labels})")
    i = [sys.input_labels.index(n) for n in ins]
    o = [sys.output_labels.index(n) for n in outs]
    return control.ss(sys.A, sys.B[:, i], sys.C[o], sys.D[np.ix_(o, i)], states=sys.state_labels,
                      inputs=ins, outputs=outs, name=sys.name)


def freqresp(sys, f_hz) -> np.ndarray:
    """H(j 2 pi f) = C (j w I - A)^-1 B + D (`modal.transfer`); shape (outputs, inputs, freqs)."""
    from pilotbdft.analysis.linear.modal import transfer
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    return transfer(A, B, C, f_hz) + D[:, :, None]


def _like(sys, A, B, C, D, states):
    return control.ss(A, B, C, D, states=states, inputs=sys.input_labels,
                      outputs=sys.output_labels, name=sys.name)


def _grid(band, n_states):
    # large dense solves are slow where BLAS threads compete for cores: a coarser grid there
    return np.geomspace(band[0], band[1], 200 if n_states <= 40 else 24)


def _max_err(sys, red, band):
    g = _grid(band, sys.nstates)
    return float(np.max(np.abs(freqresp(sys, g) - freqresp(red, g))))


def _minimal(sys, tol):
    """Split off the neutral subspace (|lambda| <= tol): ordered Schur, then decouple."""
    A, B, C = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C))
    T, Z, k = sla.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) > tol)
    X = sla.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])
    Bz, Cz = Z.T @ B, C @ Z
    A1, B1, C1 = T[:k, :k], Bz[:k] - X @ Bz[k:], Cz[:, :k]
    return A1, B1, C1


def _balance(A, B, C):
    """Square-root balanced realisation; returns (Ab, Bb, Cb, Hankel singular values)."""
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)

    def sqrt_factor(W):   # W = L L^T for a (numerically) semidefinite W
        w, V = np.linalg.eigh(0.5 * (W + W.T))
        return V * np.sqrt(np.clip(w, 0, None))
    Lc, Lo = sqrt_factor(Wc), sqrt_factor(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    keep = s > s[0] * 1e-14
    U, s, Vt = U[:, keep], s[keep], Vt[keep]
    Si = np.diag(s ** -0.5)
    Tl, Tr = Si @ U.T @ Lo.T, Lc @ Vt.T @ Si   # Tl Tr = I
    return Tl @ A @ Tr, Tl @ B, C @ Tr, s


def reduce(sys, method="minimal", order=None, max_hz=None, neutral_tol=1e-4,
           band=(0.05, 50.0)):
    """Reduce a state-space model; returns (reduced StateSpace, Reduction).

    The minimal step always runs first (the neutral subspace has no effect on the response:
    its measured effect is in `error_measured`). Balanced truncation keeps `order` states
    (default: Hankel values above 1e-9 of the largest); modal keeps modes below `max_hz`
    (default 50 Hz) and residualises faster ones, matching the DC gain."""
    if method not in ("minimal", "balanced", "modal"):
        raise ValueError(f"reduction must be 'minimal', 'balanced' or 'modal', got {method!r}")
    n_full = sys.nstates
    D = np.asarray(sys.D, float)
    A1, B1, C1 = _minimal(sys, neutral_tol)
    if np.max(np.real(np.linalg.eigvals(A1)), initial=-np.inf) >= 0 and method == "balanced":
        raise ValueError("balanced truncation needs a stable model; this one has unstable modes")
    if method == "minimal":
        red = _like(sys, A1, B1, C1, D, [f"x{i}" for i in range(A1.shape[0])])
        info = Reduction("minimal", n_full, red.nstates)
    elif method == "balanced":
        Ab, Bb, Cb, hsv = _balance(A1, B1, C1)
        r = int(order) if order is not None else int(np.sum(hsv > 1e-9 * hsv[0]))
        r = max(1, min(r, hsv.size))
        red = _like(sys, Ab[:r, :r], Bb[:r], Cb[:, :r], D, [f"balanced{i}" for i in range(r)])
        info = Reduction("balanced", n_full, r, float(2 * np.sum(hsv[r:])),
                         hankel_singular_values=[float(v) for v in hsv])
    else:
        red = _modal(sys, A1, B1, C1, D, 50.0 if max_hz is None else float(max_hz))
        info = Reduction("modal", n_full, red.nstates)
    info.check_band_hz = tuple(band)
    info.error_measured = _max_err(sys, red, band)
    return red, info


def _modal(sys, A, B, C, D, max_hz):
    """Keep modes with |lambda| <= 2 pi max_hz; the rest enter as their static gain."""
    T, Z, k = sla.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) <= 2 * np.pi * max_hz)
    X = sla.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])
    Bz, Cz = Z.T @ B, C @ Z
    As, Bs, Cs = T[:k, :k], Bz[:k] - X @ Bz[k:], Cz[:, :k]
    Af, Bf, Cf = T[k:, k:], Bz[k:], Cz[:, k:] + Cz[:, :k] @ X
    Dr = D - Cf @ np.linalg.solve(Af, Bf) if Af.size else D
    lam = np.linalg.eigvals(As)
    return _like(sys, As, Bs, Cs, Dr, [f"mode{i}" for i in range(k)]) if lam.size else \
        control.ss([], [], [], Dr, inputs=sys.input_labels, outputs=sys.output_labels)
