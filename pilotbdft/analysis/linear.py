"""Linearisation of the generated equations (exact CasADi Jacobians) and modal analysis."""
from __future__ import annotations

import casadi as ca
import numpy as np


def linearize(eq, x, p, u=None, t=0.0):
    """A = df/dx, B = df/du at (t, x, u, p)."""
    u = np.zeros(eq.u.numel()) if u is None else np.asarray(u, float)
    J = ca.Function("lin", [eq.t, eq.x, eq.u, eq.p],
                    [ca.jacobian(eq.xdot, eq.x), ca.jacobian(eq.xdot, eq.u)])
    A, B = J(t, x, u, p)
    return np.array(A), np.array(B)


def modes(A, min_hz=1e-3):
    """Oscillatory modes of A: (natural frequency Hz, damping ratio), sorted by frequency.
    Zero eigenvalues (neutral states such as positions and work integrals) are dropped."""
    lam = np.linalg.eigvals(A)
    lam = lam[np.imag(lam) > 0]
    wn = np.abs(lam)
    keep = wn / (2 * np.pi) > min_hz
    wn, lam = wn[keep], lam[keep]
    order = np.argsort(wn)
    return wn[order] / (2 * np.pi), (-np.real(lam) / wn)[order]


def spurious_modes(pm, pvec=None, x=None, threshold_hz=None):
    """Modes the singular perturbation adds: those of the soft-pivot model above the highest
    mode of the exact-constraint model (the same arm and stick with the loop closed by a
    multiplier). Returns (frequencies Hz, damping ratios) of the soft model's extra modes."""
    from ..pilot.assembly import build_pilot_model
    eq = pm.equations()
    pvec = eq.param_vector(None) if pvec is None else pvec
    x = eq.state_vector(pm.initial_state(0.0)) if x is None else x
    f_soft, z_soft = modes(linearize(eq, x, pvec)[0])
    exact = build_pilot_model(pm.params, with_pilot=pm.with_pilot, soft_pivot=False,
                              muscles=bool(pm.muscles), **{k: pm.options[k] for k in ("gravity", "normalisation", "reflex_input")})
    eqe = exact.equations()
    pe = eqe.param_vector({k: pvec[eq.param_slices[k]] for k in eqe.param_names})
    f_exact, _ = modes(linearize(eqe, eqe.state_vector(exact.initial_state(0.0)), pe)[0])
    cut = threshold_hz if threshold_hz is not None else 1.5 * (f_exact.max() if f_exact.size else 0.0)
    extra = f_soft > cut
    return f_soft[extra], z_soft[extra]
