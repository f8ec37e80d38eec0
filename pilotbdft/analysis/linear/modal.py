"""Linearisation of the generated equations (exact CasADi Jacobians) and modal analysis."""
from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

__all__ = ["linearize", "jacobian_function", "modes", "spurious_modes", "ModalSplit", "modal_split",
           "transfer", "linear_bdft", "linear_model", "input_direction"]


def jacobian_function(eq) -> ca.Function:
    """(t, x, u, p) -> (df/dx, df/du), built once per Equations object (building the
    symbolic Jacobian of the pilot model takes ~0.3 s) and kept on it."""
    from pilotbdft.bondgraph.memo import memo
    return memo(eq, "jacobian", lambda: ca.Function(
        "lin", [eq.t, eq.x, eq.u, eq.p], [ca.jacobian(eq.xdot, eq.x), ca.jacobian(eq.xdot, eq.u)]))


def linearize(eq, x, p, u=None, t=0.0):
    """A = df/dx, B = df/du at (t, x, u, p)."""
    u = np.zeros(eq.u.numel()) if u is None else np.asarray(u, float)
    A, B = jacobian_function(eq)(t, x, u, p)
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
    eq = pm.equations()
    pvec = eq.param_vector(None) if pvec is None else pvec
    x = eq.state_vector(pm.initial_state(0.0)) if x is None else x
    f_soft, z_soft = modes(linearize(eq, x, pvec)[0])
    exact = pm.rebuild(soft_pivot=False)
    eqe = exact.equations()
    pe = eqe.param_vector({k: pvec[eq.param_slices[k]] for k in eqe.param_names})
    f_exact, _ = modes(linearize(eqe, eqe.state_vector(exact.initial_state(0.0)), pe)[0])
    cut = threshold_hz if threshold_hz is not None else 1.5 * (f_exact.max() if f_exact.size else 0.0)
    extra = f_soft > cut
    return f_soft[extra], z_soft[extra]


def _feedback_states(eq) -> np.ndarray:
    """Indices of the states on which some rate depends (the others, such as work
    integrals and body positions, are pure integrals that feed nothing back)."""
    used = np.array(ca.DM(ca.jacobian_sparsity(eq.xdot, eq.x), 1)).any(axis=0)
    return np.nonzero(used)[0]


@dataclass
class ModalSplit:
    """A split into its distinct non-zero eigenvalues (eigvals, right/left eigenvectors with
    left^H right = I) and a zero cluster that is nilpotent of index <= 2 (the redundant
    states of a bond-graph model: conservation laws and their integrals). `left_null` is an
    orthonormal basis of the cluster's left invariant subspace (the conserved directions),
    computed when first asked for (two SVDs: most uses need only the resolvent)."""
    A: np.ndarray
    eigvals: np.ndarray
    right: np.ndarray
    left: np.ndarray
    AP: np.ndarray          # A times the projector on the zero cluster (nilpotent)
    P: np.ndarray           # that projector, I - right left^H

    @functools.cached_property
    def left_null(self) -> np.ndarray:
        """Orthonormal real basis of the zero cluster's left invariant subspace."""
        n = self.A.shape[0]
        null = sla.null_space(self.right.conj().T) if self.eigvals.size else np.eye(n)
        null = np.real_if_close(null, tol=1e6)
        if np.iscomplexobj(null):   # a real basis of the same (conjugation-invariant) subspace
            null = sla.orth(np.hstack([null.real, null.imag]))
        return null

    def resolvent_apply(self, s, r):
        """(s I - A)^-1 r for complex s != 0 (scalar, or one per column of r)."""
        s = np.asarray(s, complex)
        r = np.asarray(r, complex)
        lam = self.eigvals[:, None] if r.ndim > 1 else self.eigvals
        out = self.right @ ((self.left.conj().T @ r) / (s - lam))
        return out + (self.P @ r) / s + (self.AP @ r) / s ** 2


def modal_split(A, zero_tol=1e-9) -> ModalSplit:
    """Split A (see ModalSplit). Eigenvalues below zero_tol * ||A|| form the zero cluster;
    raises ValueError if that cluster is not nilpotent of index <= 2 or the non-zero
    eigenvalues are defective (the split would then be ill-conditioned)."""
    A = np.asarray(A, float)
    n = A.shape[0]
    lam, vl, vr = sla.eig(A, left=True, right=True)
    norm = max(np.linalg.norm(A, 2), 1e-300)
    keep = np.abs(lam) > zero_tol * norm
    lam, vl, vr = lam[keep], vl[:, keep], vr[:, keep]
    vr = vr / np.max(np.abs(vr), axis=0) if lam.size else vr
    # left basis with left^H right = I (also inside a repeated, semisimple eigenvalue)
    vl = np.linalg.solve(vl.conj().T @ vr, vl.conj().T).conj().T if lam.size else vl
    if lam.size and np.linalg.norm(vl.conj().T @ A @ vr - np.diag(lam)) > 1e-7 * norm * np.sqrt(lam.size):
        raise ValueError("non-zero eigenvalues of A are defective: modal split not applicable")
    P = np.eye(n) - vr @ vl.conj().T
    AP = A @ P
    if np.linalg.norm(AP @ AP) > 1e-7 * norm ** 2 * max(1.0, np.linalg.norm(P)):
        raise ValueError("zero cluster of A is not nilpotent of index <= 2")
    return ModalSplit(A, lam, vr, vl, np.real_if_close(AP, tol=1e6), np.real_if_close(P, tol=1e6))


def transfer(A, B, C, freqs_hz) -> np.ndarray:
    """C (jw I - A)^-1 B at each frequency, by direct solves: the package's one linear
    frequency response (`statespace.freqresp`, `LinearPilot.bdft` and the sensitivities'
    resonance search use it).

    Parameters
    ----------
    A : ndarray
        (n, n) state matrix.
    B, C : ndarray
        (n, m) input and (p, n) output matrices; 1-D vectors are taken as one column / row.
    freqs_hz : array_like
        Frequencies (Hz), > 0 where A is singular.

    Returns
    -------
    ndarray
        Complex, (p, m, frequencies); (frequencies,) when B and C were vectors.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    >>> G = transfer(A, np.array([0.0, 1.0]), np.array([1.0, 0.0]), [1.0])
    >>> bool(np.isclose(G[0], 1 / (4 - (2 * np.pi) ** 2 + 0.4j * 2 * np.pi)))
    True
    """
    A = np.asarray(A, float)
    vectors = np.ndim(B) == 1 and np.ndim(C) == 1
    B, C = np.atleast_2d(np.asarray(B).T).T, np.atleast_2d(C)
    f = np.atleast_1d(np.asarray(freqs_hz, float))
    eye = np.eye(A.shape[0])
    H = np.stack([C @ np.linalg.solve(2j * np.pi * fk * eye - A, B) for fk in f], axis=-1)
    return H[0, 0] if vectors else H


def linear_bdft(eq, x_eq, pvec, freqs, axis="lateral", output=None, jacobians=None):
    """Linear BDFT: gain (rad/(m/s^2)) and phase (deg) of the stick angle relative to
    a(t) = A sin(2 pi f t) along `axis`, from the linearisation at the equilibrium x_eq
    (the same convention as the nonlinear sweep). `output`: state name or index (default
    the stick angle, `stick.spring`); `jacobians`: (A, B) to use instead of those at
    (x_eq, pvec), e.g. the kink rule's (`linear_pilot.LinearPilot.jacobians`). Returns
    (gain, phase_deg) arrays."""
    A, B = linearize(eq, x_eq, pvec) if jacobians is None else jacobians
    idx = _feedback_states(eq)
    G = transfer(A[np.ix_(idx, idx)], B[idx] @ input_direction(eq, axis), _output_row(eq, idx, output), freqs)
    return np.abs(G), np.degrees(np.angle(G))


def input_direction(eq, axis="lateral") -> np.ndarray:
    """Input vector of a unit excitation: the registered airframe axis in the
    `airframe_accel` input, or (models without that input) the unit input number `axis`."""
    d = np.zeros(eq.u.numel())
    if "airframe_accel" in eq.input_slices:
        from pilotbdft.vehicle.excitation import get_axis
        sl = eq.input_slices["airframe_accel"]
        d[sl] = get_axis(axis).vector()
    else:
        d[int(axis)] = 1.0
    return d


def linear_model(eq, x_eq, pvec, axis="lateral", output=None, jacobians=None):
    """(ModalSplit, b, c) of the linearisation reduced to the states that feed back
    (`jacobians`: as in `linear_bdft`)."""
    A, B = linearize(eq, x_eq, pvec) if jacobians is None else jacobians
    idx = _feedback_states(eq)
    return modal_split(A[np.ix_(idx, idx)]), B[idx] @ input_direction(eq, axis), _output_row(eq, idx, output)


def _output_row(eq, idx, output=None) -> np.ndarray:
    """Selector of the output state (default the stick angle) among the feedback states."""
    name = "stick.spring" if output is None else output
    out = eq.state_slices[name].start if isinstance(name, str) else int(name)
    c = (idx == out).astype(float)
    if not c.any():
        raise ValueError(f"output state {name} feeds back into no rate")
    return c
