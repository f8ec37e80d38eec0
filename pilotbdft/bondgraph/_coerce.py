"""Coercion of law parameters (numbers, vectors, matrices, CasADi expressions) to SX."""
from __future__ import annotations

import casadi as ca
import numpy as np

from pilotbdft.bondgraph._core import BondGraphError

__all__ = ["as_matrix", "as_vector"]


def as_matrix(value, n: int, m: int | None = None, what: str = "value") -> ca.SX:
    """Number -> value*I, vector -> diag, matrix/SX -> itself; checked against (n, m)."""
    m = n if m is None else m
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        v = ca.SX(value) if not isinstance(value, ca.MX) else value
        if v.shape == (1, 1) and (n, m) != (1, 1):
            return v * ca.SX.eye(n) if n == m else v * ca.SX.ones(n, m)
        if v.shape == (n, 1) and n == m and n > 1:
            return ca.diag(v)
        if v.shape != (n, m):
            raise BondGraphError(f"{what}: expected shape {(n, m)}, got {v.shape}")
        return v
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return ca.SX(float(arr) * np.eye(n, m))
    if arr.ndim == 1 and arr.size == n and n == m:
        return ca.SX(np.diag(arr))
    arr = arr.reshape(n, m) if arr.size == n * m else arr
    if arr.shape != (n, m):
        raise BondGraphError(f"{what}: expected shape {(n, m)}, got {arr.shape}")
    return ca.SX(arr)


def as_vector(value, n: int, what: str = "value") -> ca.SX:
    """Number -> n copies, vector/SX -> column of n; checked."""
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        v = ca.SX(value) if not isinstance(value, ca.MX) else value
        if v.shape == (1, 1) and n > 1:
            return v * ca.SX.ones(n, 1)
        if v.numel() != n:
            raise BondGraphError(f"{what}: expected {n} values, got shape {v.shape}")
        return ca.reshape(v, n, 1)
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise BondGraphError(f"{what}: expected {n} values, got {arr.size}")
    return ca.SX(arr)
