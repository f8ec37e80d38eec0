"""analysis/buffered.py: calls through CasADi's buffer interface give exactly what a plain
call of the same function gives (the same evaluation, only the conversions are skipped)."""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np
import pytest

from pilotbdft.analysis.buffered import Buffered


def _function():
    """Two dense arguments, a dense output and a sparse one (structural zero in the middle)."""
    x, y = ca.SX.sym("x", 3, 2), ca.SX.sym("y", 2)
    sparse = ca.SX(ca.Sparsity.triplet(3, 1, [0, 2], [0, 0]), ca.vertcat(x[0, 0] * y[1], x[2, 1]))
    return ca.Function("f", [x, y], [ca.sin(x) * y[0] + y[1], sparse])


def test_buffered_equals_plain_call_dense_and_sparse():
    f, rng = _function(), np.random.default_rng(1)
    b = Buffered(f)
    for _ in range(3):   # repeated calls with new arguments each time
        x, y = rng.standard_normal((3, 2)), rng.standard_normal(2)
        ref = [np.array(r) for r in f(x, y)]
        got = b(x, y)
        assert [g.shape for g in got] == [r.shape for r in ref]
        for g, r in zip(got, ref):
            np.testing.assert_array_equal(g, r)


def test_kept_argument_and_nonzeros():
    """An argument given as None keeps its last value; nonzeros=True returns the structural
    nonzeros in CasADi's order."""
    f, rng = _function(), np.random.default_rng(2)
    x, y = rng.standard_normal((3, 2)), rng.standard_normal(2)
    b = Buffered(f, nonzeros=True)
    b.set(1, y)
    got = b(x, None)
    ref = f(x, y)
    np.testing.assert_array_equal(got[0], np.array(ref[0].nonzeros()))
    np.testing.assert_array_equal(got[1], np.array(ref[1].nonzeros()))
    assert got[1].size == 2                     # the structural zero is not stored


def test_results_are_fresh_arrays():
    f = _function()
    b = Buffered(f)
    first = b(np.ones((3, 2)), np.array([1.0, 0.0]))[0]
    b(np.zeros((3, 2)), np.array([1.0, 0.0]))
    np.testing.assert_array_equal(first, np.full((3, 2), np.sin(1.0)))


def test_sparse_argument_refused():
    x = ca.SX.sym("x", ca.Sparsity.diag(3))
    f = ca.Function("g", [x], [ca.sum1(x)])
    with pytest.raises(ValueError, match="sparse"):
        Buffered(f)


def test_mapped_native_sized_call_and_threads():
    """A mapped function (as the harmonic balance uses it) on two threads at once, one
    Buffered each: every result equals the plain call."""
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", 2)
    f = ca.Function("h", [x, p], [ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1], x[3], x[2] ** 2)])
    F = f.map(16, "serial")
    rng = np.random.default_rng(3)
    X, P = rng.standard_normal((4, 16)), rng.standard_normal((2, 16))
    ref = np.array(F(X, P))
    out = {}

    def run(k):
        b = Buffered(F)
        for _ in range(50):
            out[k] = b(X, P)[0]
    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(2):
        np.testing.assert_array_equal(out[k], ref)
