"""Modelling and usage errors raise BondGraphError naming the culprit (element, bond,
parameter, input), never a raw CasADi RuntimeError, KeyError or TypeError."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pilotbdft.bondgraph import (C, I, Input, MSe, One, R, Se, Sf, BondGraphError, Model,
                                 Zero, generate, simulate)


def msd():
    m = Model("msd")
    k = m.param("k", 4.0, "N/m")
    j = m.add(One("v"))
    m.bond(m.add(Se("F", 1.0)), j)
    m.bond(j, m.add(I("mass", 1.0)))
    m.bond(j, m.add(C("spring", k)))
    m.bond(j, m.add(R("damper", 0.4)))
    return m


def driven():
    m = Model("driven")
    inp = m.add(Input("force"))
    src = m.add(MSe("F", lambda s: s["u"], signal_inputs=("u",)))
    m.connect_signal(inp, "u", src, "u")
    j = m.add(One("v"))
    m.bond(src, j)
    m.bond(j, m.add(I("mass", 1.0)))
    m.bond(j, m.add(R("damper", 0.4)))
    return m


def junction(sources=(), loads=(), node=None):
    """A model of one junction (a 1-junction "j" unless `node` is given), each source bonded
    into it and each load out of it."""
    m = Model()
    j = m.add(One("j") if node is None else node)
    for src in sources:
        m.bond(m.add(src), j)
    for load in loads:
        m.bond(j, m.add(load))
    return m


@pytest.fixture(scope="module")
def eq():
    return generate(msd())


@pytest.fixture(scope="module")
def eq_in():
    return generate(driven())


# --------------------------------------------------------------------------- structure


def test_unconnected_port():
    m = msd()
    m.add(C("loose_spring", 1.0))
    with pytest.raises(BondGraphError, match="loose_spring.*not connected"):
        generate(m)


def test_junction_with_a_single_bond():
    m = Model()
    m.bond(m.add(One("lonely")), m.add(C("c", 1.0)))
    with pytest.raises(BondGraphError, match="lonely"):
        generate(m)


def test_mismatched_bond_sizes():
    m = Model()
    j = m.add(One("j3", 3))
    with pytest.raises(BondGraphError, match=r"j3\.p1 -> spring\.p.*3 vs 1"):
        m.bond(j, C("spring", 1.0))
    assert not j.ports and not m.bonds and "spring" not in m.elements


def test_port_bonded_twice():
    m = Model()
    c = m.add(C("spring", 1.0))
    m.bond(m.add(One("a")), c)
    with pytest.raises(BondGraphError, match="spring.p.*already bonded"):
        m.bond(m.add(One("b")), c)


def test_duplicate_element_name():
    m = Model()
    m.add(C("spring", 1.0))
    with pytest.raises(BondGraphError, match="duplicate.*spring"):
        m.add(I("spring", 1.0))


K_UNDECLARED = ca.SX.sym("k_undeclared")   # a symbol no m.param declared

# graphs `generate` refuses, each built fresh by its own call: (sources, loads, node) and
# the culprit the error names
REFUSED = {
    "unconnected signal input": (
        lambda: ([MSe("push", lambda s: s["u"], signal_inputs=("u",))], [I("mass", 1.0)], None),
        "push.*'u'.*not connected"),
    "undeclared symbol in a stiffness": (
        lambda: ([], [C("spring", K_UNDECLARED), I("mass", 1.0)], None), "k_undeclared"),
    "undeclared symbol in a law": (
        lambda: ([], [C("spring", effort=lambda q, s: K_UNDECLARED * q), I("mass", 1.0)], None),
        "k_undeclared"),
    "causal conflict: two effort sources on a 0-junction": (
        lambda: ([Se("battery1", 1.0), Se("battery2", 2.0)], [R("r", 1.0)], Zero("node")),
        "causal conflict.*battery"),
    "failing law": (
        lambda: ([], [C("spring", effort=lambda q, s: q[5]), I("mass", 1.0)], None), "spring"),
    "law of the wrong size": (
        lambda: ([], [C("spring", effort=lambda q, s: ca.vertcat(q, q)), I("mass", 1.0)], None),
        "spring"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_refused_graph_names_the_culprit(case):
    build, culprit = REFUSED[case]
    with pytest.raises(BondGraphError, match=culprit):
        generate(junction(*build()))


def test_causal_conflict_two_flow_sources_on_one_junction():
    m = junction([Sf("pusher", 1.0), Sf("puller", -1.0)], [R("r", 1.0)])
    with pytest.raises(BondGraphError, match="causal conflict") as info:
        generate(m)
    msg = str(info.value)
    assert "puller" in msg or "pusher" in msg
    assert "j." in msg or "'j'" in msg or "j:" in msg


def test_singular_junction_structure():
    """Two 1-junctions joined by two bonds leave the effort circulating between them
    undetermined: a clear error instead of inf/nan equations."""
    m = Model()
    a, b = m.add(One("a")), m.add(One("b"))
    m.bond(a, b)
    m.bond(a, b)
    m.bond(b, m.add(C("c", 1.0, init=0.5)))
    m.bond(b, m.add(Se("src", 1.0)))
    with pytest.raises(BondGraphError, match="singular.*bond"):
        generate(m)


# --------------------------------------------------------------------------- simulate


@pytest.mark.parametrize("t_end", [-1.0, 0.0, float("nan"), float("inf"), None, "ten", [1, 2]])
def test_bad_t_end(eq, t_end):
    with pytest.raises(BondGraphError, match="t_end"):
        simulate(eq, t_end)


@pytest.mark.parametrize("grid", [[0.0], [0.0, 1.0, 0.5], [[0, 1], [2, 3]], ["a", "b"]])
def test_bad_t_grid(eq, grid):
    with pytest.raises(BondGraphError, match="t_grid"):
        simulate(eq, t_grid=grid)


def test_unknown_param_name(eq):
    with pytest.raises(BondGraphError, match="'kx'.*known: k"):
        simulate(eq, 1.0, params={"kx": 1.0})


def test_param_of_wrong_size(eq):
    with pytest.raises(BondGraphError, match="'k'"):
        simulate(eq, 1.0, params={"k": [1.0, 2.0]})
    for method in ("cvodes", "scipy"):
        with pytest.raises(BondGraphError, match="params"):
            simulate(eq, 1.0, params=np.ones(3), method=method)


def test_unknown_or_wrong_initial_state(eq):
    with pytest.raises(BondGraphError, match="'velocity'"):
        simulate(eq, 1.0, x0={"velocity": 1.0})
    with pytest.raises(BondGraphError, match="'mass'"):
        simulate(eq, 1.0, x0={"mass": [1.0, 2.0]})
    with pytest.raises(BondGraphError, match="x0"):
        simulate(eq, 1.0, x0=np.ones(5))
    with pytest.raises(BondGraphError, match="initial state 'mass' must be finite"):
        simulate(eq, 1.0, x0={"mass": np.nan})   # a NaN start would integrate to NaN silently


def test_unknown_input_name(eq, eq_in):
    with pytest.raises(BondGraphError, match="'push'"):
        simulate(eq, 1.0, inputs={"push": 1.0})
    with pytest.raises(BondGraphError, match="'push'.*force"):
        simulate(eq_in, 1.0, inputs={"push": 1.0})


@pytest.mark.parametrize("spec", [lambda t: 1 / 0, lambda t: __import__("math").sin(t),
                                  lambda t: ca.vertcat(t, t), ([0.0, 1.0], [1.0, 2.0, 3.0]),
                                  ([1.0, 0.0], [1.0, 2.0]), "strong"])
def test_bad_input_specs_name_the_input(eq_in, spec):
    with pytest.raises(BondGraphError, match="'force'"):
        simulate(eq_in, 1.0, inputs={"force": spec})


def test_unknown_output_and_method(eq):
    with pytest.raises(BondGraphError, match="nothing_like_this"):
        simulate(eq, 1.0, outputs=["nothing_like_this*"])
    with pytest.raises(BondGraphError, match="rk99"):
        simulate(eq, 1.0, method="rk99")


def test_model_queries(eq):
    with pytest.raises(BondGraphError, match="'ghost'"):
        eq.model.element("ghost")
    with pytest.raises(BondGraphError, match="'ghost'"):
        eq.model.port("ghost")
    with pytest.raises(BondGraphError, match="'k'"):
        Model().param("k", float("nan"))


def test_stateless_graph_simulates():
    """A purely resistive graph has no states: outputs only, no integrator (CVODES would
    refuse an ODE without states)."""
    m = Model()
    j = m.add(One("j"))
    m.bond(m.add(Se("E", lambda s: 2.0 + s.t)), j)
    m.bond(j, m.add(R("r", 4.0)))
    eq = generate(m)
    assert eq.nx == 0
    for method in ("cvodes", "scipy"):
        ds = simulate(eq, 1.0, n_out=11, outputs=["b2.f"], method=method)
        np.testing.assert_allclose(ds["b2.f"].values, (2.0 + ds.time.values) / 4.0)


def test_bond_names_are_unique():
    """Outputs are keyed by bond name: an automatic name must not reuse a given one, and a
    repeated explicit name is an error (it used to merge two bonds' outputs silently)."""
    m = Model()
    j = m.add(One("v"))
    m.bond(m.add(Se("F", 1.0)), j, name="b2")
    b = m.bond(j, m.add(R("r", 2.0)))
    assert b.name != "b2"
    with pytest.raises(BondGraphError, match="duplicate bond name 'b2'"):
        m.bond(j, R("r2", 2.0), name="b2")
    # a failed bond leaves the model as it was (no dangling junction port, no element)
    assert len(j.ports) == 2 and "r2" not in m.elements
    eq = generate(m)
    assert float(ca.DM(eq.outputs[f"{b.name}.f"])) == 0.5
    assert float(ca.DM(eq.outputs["b2.e"])) == 1.0
