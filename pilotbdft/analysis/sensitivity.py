"""Exact derivatives of the linearised BDFT with respect to every model parameter.

At the static equilibrium x*(p) the stick's response to lateral airframe acceleration is
G(jw) = c^T (jw I - A)^-1 b, A = df/dx, b = df/du (lateral column), c picks the stick
angle. With X = M^-1 b, lam = M^-T c (M = jw I - A):

    dG/dp = lam^T (dA X + db)                         (adjoint of the linear solve)

where dA, db are TOTAL derivatives along the equilibrium: d/dp = d/dp|_x + d/dx . dx*/dp.
dx*/dp follows from the implicit function theorem on the 7 x 7 force balance of the
configuration (`pilot.configuration`): dz/dp = -F_z^-1 F_p, dx* = X_z dz + X_p. The
bilinear forms w^T (A v + beta b) are differentiated by CasADi (reverse mode, exact).

Resonance w* is the maximum of g = ln|G(jw)| (continuous, on the linearised response,
found by Newton on g_w = 0); peak = |G(jw*)|. Exactly (with Y = M^-1 X, Z = M^-T lam):

    G_w = -j lam^T X,   G_ww = -2 lam^T Y,   d(lam^T X)/dp = lam^T dA Y + Z^T (dA X + db)
    d peak/dp = |G| g_p (envelope theorem),  dw*/dp = -g_wp / g_ww

Derivatives are with respect to the model's parameter vector (the setting parameters and
any data-file quantities built symbolic, see `pilot.symbolic`).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from pilotbdft.pilot.configuration import state_map
from pilotbdft.pilot.reader import input_data, load_pilot_data
from pilotbdft.analysis.equilibrium import static_equilibrium
from pilotbdft.vehicle.excitation import get_axis
from pilotbdft.analysis.linear.pilot import rule_points

__all__ = ["ResponseSensitivity", "response_sensitivity", "linear_gain", "datafile_entries",
           "datafile_chain", "ResponseForms"]


@dataclass
class ResponseSensitivity:
    """Linearised response and its derivatives with respect to the parameter vector p.

    d_log_gain[i, k] = d ln|G(f_i)| / dp_k; d_phase_deg[i, k] = d phase(f_i) / dp_k (deg);
    d_log_resonance[k] = d ln f* / dp_k; d_log_peak[k] = d ln|G(f*)| / dp_k."""
    frequency_hz: np.ndarray
    gain: np.ndarray
    phase_deg: np.ndarray
    d_log_gain: np.ndarray
    d_phase_deg: np.ndarray
    resonance_hz: float
    peak_gain: float
    d_log_resonance: np.ndarray
    d_log_peak: np.ndarray
    pvec: np.ndarray
    x_eq: np.ndarray
    equilibrium_residual: float
    z_eq: np.ndarray = None


class ResponseForms:
    """CasADi functions of one model: A, b, the bilinear form's gradient, the
    equilibrium's configuration derivatives."""

    def __init__(self, pm, axis="lateral"):
        eq = pm.equations()
        self.eq, self.nx = eq, eq.nx
        sl = eq.input_slices["airframe_accel"]
        direction = np.zeros(eq.u.numel())
        direction[sl] = get_axis(axis).vector()
        zero = ca.SX.zeros(1 + eq.u.numel())
        xdot = ca.substitute(eq.xdot, ca.vertcat(eq.t, eq.u), zero)
        A = ca.jacobian(xdot, eq.x)
        b = ca.substitute(ca.mtimes(ca.jacobian(eq.xdot, eq.u), ca.DM(direction)),
                          ca.vertcat(eq.t, eq.u), zero)
        self.Ab = ca.Function("Ab", [eq.x, eq.p], [A, b])
        v, w, beta = ca.SX.sym("v", self.nx), ca.SX.sym("w", self.nx), ca.SX.sym("beta")
        S = ca.dot(w, ca.mtimes(A, v) + beta * b)
        self.dS = ca.Function("dS", [eq.x, eq.p, v, w, beta],
                              [ca.jacobian(S, eq.x), ca.jacobian(S, eq.p)])
        z = ca.SX.sym("z", 7)
        Xz = state_map(pm)(z, eq.p)
        F = ca.substitute(xdot, eq.x, Xz)
        self.config = ca.Function("config", [z, eq.p], [ca.jacobian(F, z), ca.jacobian(F, eq.p),
                                                          ca.jacobian(Xz, z), ca.jacobian(Xz, eq.p)])
        self._maps = {}
        self.c = np.zeros(self.nx)
        self.c[eq.state_slices[pm.stick_state].start] = 1.0

    def total(self, x, p, dxdp, v, w, beta):
        """Total derivative (along the equilibrium) of w^T (A v + beta b) for complex v, w
        (vectors, or matrices with one pair per column: one batched CasADi call)."""
        V, W = np.atleast_2d(np.asarray(v).T).T, np.atleast_2d(np.asarray(w).T).T
        k = V.shape[1]
        if k not in self._maps:
            self._maps[k] = self.dS.map(k)
        X, P = np.repeat(np.asarray(x)[:, None], k, 1), np.repeat(np.asarray(p)[:, None], k, 1)

        def real(vv, ww, bb):
            gx, gp = self._maps[k](X, P, vv, ww, np.full((1, k), bb))
            return np.array(gp).reshape(k, -1) + np.array(gx).reshape(k, -1) @ dxdp
        re = real(V.real, W.real, beta) - real(V.imag, W.imag, 0.0)
        im = real(V.imag, W.real, 0.0) + real(V.real, W.imag, beta)
        out = re + 1j * im
        return out[0] if np.ndim(v) == 1 else out


def _lu(A, omega):
    """Sparse LU of M = jw I - A (SuperLU: single-threaded, so no BLAS thread contention
    on a busy machine; A is sparse)."""
    return splu(sp.csc_matrix(1j * omega * sp.identity(A.shape[0]) - sp.csc_matrix(A)))


def _solves(A, b, c, omega):
    lu = _lu(A, omega)
    return lu, lu.solve(b.astype(complex)), lu.solve(c.astype(complex), trans="T")


def linear_gain(A, b, c, freqs_hz) -> np.ndarray:
    """G(j 2 pi f) = c^T (jw I - A)^-1 b for each frequency (complex; `modal.transfer`)."""
    from pilotbdft.analysis.linear.modal import transfer
    return np.atleast_1d(transfer(A, np.ravel(b), np.ravel(c), freqs_hz))


def _resonance(A, b, c, f_lo, f_hi, n=200):
    """w* maximising |G| on [f_lo, f_hi] Hz: dense grid, then Newton on g_w = 0."""
    grid = np.geomspace(f_lo, f_hi, n)
    w = 2 * np.pi * grid[int(np.argmax(np.abs(linear_gain(A, b, c, grid))))]
    for _ in range(20):
        M, X, lam = _solves(A, b, c, w)
        G, Gw = c @ X, -1j * (lam @ X)
        Gww = -2 * (lam @ M.solve(X))
        g_w, g_ww = np.real(Gw / G), np.real(Gww / G - (Gw / G) ** 2)
        step = -g_w / g_ww if g_ww < 0 else 0.0
        w = float(np.clip(w + step, 2 * np.pi * f_lo, 2 * np.pi * f_hi))
        if abs(step) < 1e-10 * w:
            break
    return w


def response_sensitivity(pm, pvec, freqs, axis="lateral", band=(0.3, 20.0), forms=None,
                         z0=None, resonance=True):
    """G and its exact derivatives at the static equilibrium of parameter vector `pvec`
    (see module doc). `band` (Hz) bounds the search for the resonance (skipped, NaN, with
    `resonance=False`); `z0` starts the equilibrium search (default: free response);
    `forms` reuses the CasADi functions of an earlier call on the same model."""
    forms = forms or ResponseForms(pm, axis)
    pvec = np.asarray(pvec, float)
    z, x, resid = static_equilibrium(pm, pvec, z0=z0)
    Fz, Fp, Xz, Xp = (np.array(v) for v in forms.config(z, pvec))
    dzdp = -np.linalg.lstsq(Fz, Fp, rcond=None)[0]
    dxdp = Xz @ dzdp + Xp
    # the linear pilot's kink rule: Jacobians weighted over its points, the slopes held fixed
    points, weights = rule_points(pm, x, pvec)[:2]
    rule = lambda fn: np.tensordot(weights, [np.array(fn(q)) for q in points], axes=1)
    A, b = (rule(lambda q: forms.Ab(x, q)[k]) for k in (0, 1))
    total = lambda *args: rule(lambda q: forms.total(x, q, dxdp, *args))
    b, c = b.ravel(), forms.c
    freqs = np.asarray(freqs, float)
    sols = [_solves(A, b, c, 2 * np.pi * f)[1:] for f in freqs]
    Xs, lams = np.column_stack([s[0] for s in sols]), np.column_stack([s[1] for s in sols])
    G = c @ Xs
    dG = total(Xs, lams, 1.0) / G[:, None]
    dlg, dph = np.real(dG), np.degrees(np.imag(dG))
    if not resonance:
        nan = np.full(pvec.size, np.nan)
        return ResponseSensitivity(freqs, np.abs(G), np.degrees(np.angle(G)), dlg, dph,
                                   np.nan, np.nan, nan, nan, pvec, x, resid, z)
    w = _resonance(A, b, c, *band)
    M, X, lam = _solves(A, b, c, w)
    Y, Z = M.solve(X), M.solve(lam, trans="T")
    Gs, Gw, Gww = c @ X, -1j * (lam @ X), -2 * (lam @ Y)
    dG = total(X, lam, 1.0)
    dGw = -1j * (total(Y, lam, 0.0) + total(X, Z, 1.0))
    g_ww = np.real(Gww / Gs - (Gw / Gs) ** 2)
    g_wp = np.real(dGw / Gs - Gw * dG / Gs ** 2)
    return ResponseSensitivity(freqs, np.abs(G), np.degrees(np.angle(G)), dlg, dph,
                               w / (2 * np.pi), float(np.abs(Gs)),
                               -g_wp / g_ww / w, np.real(dG / Gs), pvec, x, resid, z)


# ----------------------------------------------------------- data-file entries (chain rule)


def datafile_entries(raw) -> list:
    """(path, node) of every number of the input data (the TOML structure): inline tables
    {value, unit, source}; muscles and heads addressed by label / MoBL name."""
    out = []

    def walk(node, path):
        if isinstance(node, dict):
            if "value" in node and "unit" in node:
                out.append((path, node))
                return
            for k, v in node.items():
                walk(v, f"{path}.{k}" if path else k)
        elif isinstance(node, list):
            for i, it in enumerate(node):
                tag = (it.get("label") or it.get("mobl_name") or i) if isinstance(it, dict) else i
                walk(it, f"{path}[{tag}]")
    walk(raw, "")
    return out


def _scaled_quantities(params, path, factor):
    """Model quantities (flat, by path) after scaling one data-file entry by `factor`."""
    import copy
    import warnings

    from pilotbdft.pilot.symbolic import model_quantities
    raw = input_data(params)
    node = dict(datafile_entries(raw))[path]
    node["value"] = (np.asarray(node["value"], float) * factor).tolist()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return model_quantities(load_pilot_data(copy.deepcopy(raw), params.path))


def datafile_chain(params, eq, step=1e-5, progress=None, paths=None):
    """d p / d ln s for every data-file entry scaled by s (columns), p the model's
    parameter vector (rows; entries of non-symbolic quantities stay 0). The loader's
    derived quantities (hand lumping, stick spring = force_gradient L^2, posture
    kinematics, frame changes) are differentiated by central differences of the loader
    (plain NumPy, smooth): relative error ~1e-9. `paths`: a subset (default all).
    Returns (paths, T, failed paths)."""
    paths = [p for p, _ in datafile_entries(input_data(params))] if paths is None else list(paths)
    T = np.zeros((eq.p.numel(), len(paths)))
    failed = []
    for j, path in enumerate(paths):
        try:
            up, dn = (_scaled_quantities(params, path, 1 + s * step) for s in (1, -1))
        except ValueError:   # the loader rejects the changed data (e.g. a grip out of reach)
            failed.append(path)
            T[:, j] = np.nan
            continue
        for name in eq.param_names:
            if name in up:
                T[eq.param_slices[name], j] = (up[name] - dn[name]) / (2 * step)
        if progress:
            progress()
    return paths, T, failed
