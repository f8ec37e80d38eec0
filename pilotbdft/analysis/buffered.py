"""CasADi functions called on NumPy arrays without conversion overhead.

A Python call of a CasADi function converts every argument to a DM and every result back:
for the pilot's rates at 16 instants (1664 numbers out) that costs ~0.33 ms, while the
native code itself runs in ~0.09 ms (benchmarks/periodic.py). `Buffered` evaluates through
CasADi's `Function.buffer()`: the arguments and results live in NumPy arrays that the
function reads and writes in place, so a call costs the evaluation alone. An argument that
does not change between calls (the parameters) is written once. Not thread-safe: one
`Buffered` per caller (thread), as each problem object keeps its own.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["Buffered"]


class Buffered:
    """fn(*args) on NumPy arrays: dense arguments (any shape with fn's element count, read
    column-major as CasADi stores them), results as NumPy arrays of fn's output shapes
    (dense) or, with `nonzeros=True`, as the vectors of their structural nonzeros."""

    def __init__(self, fn: ca.Function, nonzeros=False):
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"{fn.name()}: argument {fn.name_in(i)} is sparse; "
                                 "Buffered takes dense arguments only")
        self.fn, self.nonzeros = fn, bool(nonzeros)
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._dense = [fn.nnz_out(i) == fn.numel_out(i) for i in range(fn.n_out())]
        self._buffer, self._eval = fn.buffer()
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def set(self, i, value):
        """Write argument i (kept until set again)."""
        np.copyto(self._args[i], np.ravel(np.asarray(value, float), order="F"))

    def __call__(self, *args):
        """Evaluate; an argument given as None keeps its last value. Returns a list of
        fresh arrays (one per output)."""
        for i, a in enumerate(args):
            if a is not None:
                self.set(i, a)
        self._eval()
        if self._buffer.ret():
            raise RuntimeError(f"evaluation of {self.fn.name()} failed")
        return [self._result(i) for i in range(len(self._res))]

    def _result(self, i):
        r = self._res[i]
        if self.nonzeros:
            return r.copy()
        shape = self.fn.size_out(i)
        if self._dense[i]:
            return r.reshape(shape, order="F").copy()
        dm = ca.DM(self.fn.sparsity_out(i), r)
        return np.array(ca.densify(dm))
