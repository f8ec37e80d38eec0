"""Exact gradients of the task costs in the reflex gains: an adjoint Lyapunov equation.

At fixed c the cost's gain-dependent part is J_dyn = tr(W C_s P C_s^T), P solving
A_s P + P A_s^T + B_s B_s^T = 0 for the pilot in series with the shaping filter, W the
diagonal weights of the task's terms (`output_weights`). Its derivative in a gain g is

    dJ/dg = 2 tr(Q (dA_s/dg) P) + 2 tr(W C_s P (dC_s/dg)^T),
    A_s^T Q + Q A_s + C_s^T W C_s = 0,

one more Lyapunov equation for any number of gains (B_s holds only the filter's input).

The parameter derivatives of the full linear pilot's (A, B, C, D) come from the model
itself: at a fixed state the Jacobians are affine in (kp, kv) (the clip argument
a0 + kp x + kv v, delayed or not, is affine in the gains; its slope is 1 off the kink; and
at the operating point the stretch and lengthening speed are zero, so neither the
equilibrium nor the activation there moves with the gains), so d(A, B, C, D)/dkp is the
difference of the Jacobians at gains kp + 1 and kp at the same state, exact up to
round-off (`tests/test_tasks.py` checks the affinity and the whole gradient against
central differences of the cost, which re-solve every equilibrium).

The reduction to the non-neutral part (`cost.minimal_part`: ordered Schur form and
Sylvester decoupling into diag(A1, A0), A0 the redundant coordinates' neutral block) is
differentiated too: with the perturbation's blocks d11, d10, d01 in the decoupled
coordinates, the perturbed non-neutral block is decoupled again to first order by
E (A1 E - E A0 = -d10) and F (A0 F - F A1 = -d01), so

    dA1 = d11,   dB1 = dB~_1 - E B0,   dC1 = dC~_1 + C0 F.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["decoupling", "triangular_sylvester", "reduced_derivatives", "output_weights", "h2_gradient"]


def decoupling(A, tol=1e-4) -> tuple:
    """The similarity S (and its inverse) that block-diagonalises A into
    diag(A1, A0), A0 holding the eigenvalues with |lambda| <= tol (as `cost.minimal_part`).

    Parameters
    ----------
    A : array_like
        Square matrix.
    tol : float
        Eigenvalue magnitude (1/s) below which a mode is neutral.

    Returns
    -------
    tuple
        (S, S_inv, T, k): S_inv A S = diag(A1, A0) = diag(T[:k, :k], T[k:, k:]), the
        blocks of the real Schur form T, A1 of size k.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [0.0, -2.0]])
    >>> S, Si, T, k = decoupling(A)
    >>> k, np.allclose(Si @ A @ S, np.diag([-2.0, 0.0]))
    (1, True)
    """
    A = np.asarray(A, float)
    T, Z, k = sla.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) > tol)
    X = triangular_sylvester(T[:k, :k], T[k:, k:], -T[:k, k:])
    n = A.shape[0]
    M, Mi = np.eye(n), np.eye(n)
    M[:k, k:], Mi[:k, k:] = X, -X
    return Z @ M, Mi @ Z.T, T, k


def triangular_sylvester(T1, T2, R) -> np.ndarray:
    """X with T1 X - X T2 = R, T1 and T2 quasi-triangular (real Schur blocks): LAPACK
    trsyl, no further Schur decomposition.

    Parameters
    ----------
    T1, T2 : ndarray
        Upper quasi-triangular matrices with no common eigenvalue.
    R : ndarray
        Right-hand side.

    Returns
    -------
    ndarray
        The solution X.

    Examples
    --------
    >>> T1, T2 = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[0.5]])
    >>> R = np.array([[1.0], [2.0]])
    >>> X = triangular_sylvester(T1, T2, R)
    >>> bool(np.allclose(T1 @ X - X @ T2, R))
    True
    """
    if R.size == 0:
        return np.zeros_like(R)
    X, scale, info = sla.lapack.dtrsyl(T1, T2, R, isgn=-1)
    if info < 0:
        raise ValueError(f"trsyl: argument {-info} invalid")
    return X / scale


def reduced_derivatives(A, B, C, directions, tol=1e-4) -> tuple:
    """The non-neutral part (A1, B1, C1) of (A, B, C) and its first-order change along
    each direction (dA, dB, dC) of the full matrices.

    Parameters
    ----------
    A, B, C : array_like
        The full state-space matrices.
    directions : list of tuple
        (dA, dB, dC) per parameter.
    tol : float
        Eigenvalue magnitude below which a mode is neutral.

    Returns
    -------
    tuple
        ((A1, B1, C1), [(dA1, dB1, dC1), ...]).

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [0.0, -2.0]]); B = np.array([[0.0], [1.0]])
    >>> C = np.array([[0.0, 1.0]])
    >>> (A1, B1, C1), d = reduced_derivatives(A, B, C, [(np.diag([0.0, -1.0]), 0 * B, 0 * C)])
    >>> round(float(d[0][0][0, 0]), 12)   # the pole -2 moves by -1
    -1.0
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    S, Si, T, k = decoupling(A, tol)
    Bt, Ct = Si @ B, C @ S
    A1, A0, B0, C0 = T[:k, :k], T[k:, k:], Bt[k:], Ct[:, k:]   # Schur blocks, as trsyl needs
    out = []
    for dA, dB, dC in directions:
        d = Si @ np.asarray(dA, float) @ S
        dBt, dCt = Si @ np.asarray(dB, float), np.asarray(dC, float) @ S
        E = triangular_sylvester(A1, A0, -d[:k, k:])   # A1, A0: Schur blocks
        F = triangular_sylvester(A0, A1, -d[k:, :k])
        out.append((d[:k, :k], dBt[:k] - E @ B0, dCt[:, :k] + C0 @ F))
    return (A1, Bt[:k], Ct[:, :k]), out


def output_weights(task, reference, weight, n_activations) -> np.ndarray:
    """The weights of the outputs (stick angle, grip force, activations) in the task's cost.

    Parameters
    ----------
    task : {"position", "force", "relax"}
        The task.
    reference : dict
        The reference pilot's terms (`TaskPilot.reference`).
    weight : float
        The effort weight w.
    n_activations : int
        Number of activation outputs.

    Returns
    -------
    ndarray
        One weight per output: J_dyn = sum_k W_k Var(y_k).

    Examples
    --------
    >>> ref = {"stick_angle_variance_rad2": 2.0, "grip_force_variance_N2": 4.0, "effort": 0.5}
    >>> output_weights("position", ref, 1.0, 2).tolist()
    [0.5, 0.0, 2.0, 2.0]
    """
    eff = 1.0 / reference["effort"]
    head = {"position": [1.0 / reference["stick_angle_variance_rad2"], 0.0],
            "force": [0.0, 1.0 / reference["grip_force_variance_N2"]],
            "relax": [0.0, 0.0]}[task]
    return np.array(head + [(1.0 if task == "relax" else weight) * eff] * n_activations)


def h2_gradient(series, noise, W, directions) -> tuple:
    """J = tr(W C P C^T) of a system in series with a shaping filter, and dJ per direction.

    Parameters
    ----------
    series : tuple
        (A1, B1, C1, D1) of the (reduced) pilot.
    noise : control.StateSpace
        The strictly proper shaping filter (white noise of unit intensity in).
    W : array_like
        Output weights (diagonal).
    directions : list of tuple
        (dA1, dB1, dC1, dD1) per parameter.

    Returns
    -------
    tuple
        (J, ndarray of dJ per direction).

    Examples
    --------
    >>> import control
    >>> F = control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> a = -1.0   # G = 1/(s - a): dJ/da against central differences
    >>> J = lambda a: h2_gradient(([[a]], [[1.0]], [[1.0]], [[0.0]]), F, [1.0], [])[0]
    >>> _, g = h2_gradient(([[a]], [[1.0]], [[1.0]], [[0.0]]), F, [1.0],
    ...                    [([[1.0]], [[0.0]], [[0.0]], [[0.0]])])
    >>> bool(abs(g[0] - (J(a + 1e-6) - J(a - 1e-6)) / 2e-6) < 1e-6)
    True
    """
    Af, Bf, Cf = (np.asarray(M, float) for M in (noise.A, noise.B, noise.C))
    A1, B1, C1, D1 = (np.asarray(M, float) for M in series)
    nf, n = Af.shape[0], A1.shape[0]
    As = np.block([[Af, np.zeros((nf, n))], [B1 @ Cf, A1]])
    Bs = np.vstack([Bf, np.zeros((n, Bf.shape[1]))])
    Cs = np.hstack([D1 @ Cf, C1])
    Wd = np.diag(np.asarray(W, float))
    P = sla.solve_continuous_lyapunov(As, -Bs @ Bs.T)
    J = float(np.trace(Wd @ Cs @ P @ Cs.T))
    if not directions:
        return J, np.zeros(0)
    Q = sla.solve_continuous_lyapunov(As.T, -Cs.T @ Wd @ Cs)
    grad = []
    for dA1, dB1, dC1, dD1 in directions:
        dA1, dB1, dC1, dD1 = (np.asarray(M, float) for M in (dA1, dB1, dC1, dD1))
        dAs = np.block([[np.zeros((nf, nf + n))], [dB1 @ Cf, dA1]])
        dCs = np.hstack([dD1 @ Cf, dC1])
        grad.append(2.0 * np.trace(Q @ dAs @ P) + 2.0 * np.trace(Wd @ Cs @ P @ dCs.T))
    return J, np.array(grad)
