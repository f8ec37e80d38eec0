"""Property-based: random connected graphs of 0/1-junctions and one-port elements (Se, Sf,
C, I, R), with random bond directions and bond size 1 or 2, either get a causality and
equations (whose rates and outputs are finite at x0, and whose junction structure is
power-continuous) or raise BondGraphError, never any other exception. The listing and
the DOT drawing work on all of them, before and after causality assignment."""
from __future__ import annotations

import casadi as ca
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pilotbdft.bondgraph import (C, I, One, R, Se, Sf, BondGraphError, Model, Zero, generate,
                                 listing, to_dot)

KINDS = ("Se", "Sf", "C", "I", "R")


@st.composite
def random_graphs(draw):
    n_j = draw(st.integers(1, 5))
    size = draw(st.sampled_from([1, 1, 2]))
    m = Model("random")
    js = [m.add((Zero if draw(st.booleans()) else One)(f"j{i}", size)) for i in range(n_j)]
    # a spanning tree over the junctions, then a few extra (loop-closing) bonds
    for i in range(1, n_j):
        a, b = js[draw(st.integers(0, i - 1))], js[i]
        m.bond(*((a, b) if draw(st.booleans()) else (b, a)))
    if n_j > 1:
        for _ in range(draw(st.integers(0, 2))):
            a = draw(st.integers(0, n_j - 1))
            b = draw(st.integers(0, n_j - 2))
            b = b + 1 if b >= a else b
            m.bond(js[a], js[b])
    n_el = draw(st.integers(1, 7))
    # mostly valid graphs: usually give every junction at least two bonds first
    fill = [j for j in js for _ in range(2 - min(2, len([p for p in j.ports.values()])))]
    targets = [j for j in fill if draw(st.integers(0, 9)) > 0]
    targets += [js[draw(st.integers(0, n_j - 1))] for _ in range(max(0, n_el - len(targets)))]
    for k, j in enumerate(targets):
        kind = draw(st.sampled_from(KINDS))
        val = draw(st.floats(0.2, 5.0))
        init = draw(st.floats(-1.0, 1.0))
        el = {"Se": lambda: Se(f"Se{k}", val, size=size),
              "Sf": lambda: Sf(f"Sf{k}", val, size=size),
              "C": lambda: C(f"C{k}", val, size=size, init=init),
              "I": lambda: I(f"I{k}", val, size=size, init=init),
              "R": lambda: R(f"R{k}", val, size=size)}[kind]()
        m.bond(*((el, j) if draw(st.booleans()) else (j, el)))
    return m


@settings(deadline=None, max_examples=50, suppress_health_check=[HealthCheck.too_slow])
@given(random_graphs())
def test_random_graph_gets_causality_or_a_clear_error(model):
    assert listing(model) and to_dot(model)          # before causality: no crash
    try:
        eq = generate(model)
    except BondGraphError as exc:
        assert str(exc)
        assert listing(model) and to_dot(model)      # a half-assigned graph still draws
        return
    assert "causality: not assigned" not in listing(eq)
    u0 = np.zeros(eq.u.numel())
    xdot = np.array(eq.function()(0.0, eq.x0, u0, eq.p_default), dtype=float).ravel()
    assert xdot.shape == (eq.nx,) and np.all(np.isfinite(xdot))
    f_out, names, sizes = eq.output_function()
    y = np.array(f_out(0.0, eq.x0, u0, eq.p_default), dtype=float).ravel()
    assert np.all(np.isfinite(y))
    # power continuity of the junction structure: the powers into all one-ports sum to 0
    total = 0.0
    for el in model.elements.values():
        if el.kind in KINDS:
            b = el.p.bond
            p = float(ca.Function("p", [eq.t, eq.x, eq.u, eq.p], [eq.outputs[f"{b.name}.power"]])(
                0.0, eq.x0, u0, eq.p_default))
            total += p if b.head.element is el else -p
    scale = 1.0 + float(np.sum(np.abs(y)))
    assert abs(total) < 1e-9 * scale
