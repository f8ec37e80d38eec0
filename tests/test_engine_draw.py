"""Text listing and Graphviz drawing of bond graphs."""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from pilotbdft.bondgraph import (C, I, Input, MSe, One, R, Se, BondGraphError, Model, Zero,
                                 generate, listing, render, to_dot)
from pilotbdft.bondgraph import draw as draw_module
from pilotbdft.mechanics import Ground, RigidBody, spherical_joint
from pilotbdft.mechanics.joints import JointSpring


def msd():
    m = Model("msd")
    k = m.param("k", 4.0, "N/m")
    j = m.add(One("v"))
    m.bond(m.add(Se("F", 1.0)), j, name="b_force")
    m.bond(j, m.add(I("mass", 1.0)), name="b_mass")
    m.bond(j, m.add(C("spring", k)), name="b_spring")
    m.bond(j, m.add(R("damper", 0.4)), name="b_damper")
    return m


def pendulum_pair():
    m = Model("dp")
    g = np.array([0, -9.81, 0])
    gr = Ground(m)
    b1 = RigidBody(m, "b1", 1.0, np.diag([0.02, 0.01, 0.08]), com=(0, -0.5, 0), gravity=g)
    b2 = RigidBody(m, "b2", 0.7, np.diag([0.02, 0.01, 0.04]), com=(0, -0.4, 0),
                   origin0=(0, -1, 0), gravity=g)
    spherical_joint(m, "j1", gr, b1, (0, 0, 0), (0, 0, 0))
    spherical_joint(m, "j2", b1, b2, (0, -1, 0), (0, 0, 0), JointSpring(stiffness=2.0, damping=0.1))
    return m


def dot_edges(dot):
    return re.findall(r'^\s*"([^"]+)" -> "([^"]+)" \[(.*)\];$', dot, flags=re.M)


def test_listing_before_causality_names_elements_and_bonds():
    m = msd()
    text = listing(m)
    for el in m.elements.values():
        assert re.search(rf"^\s+{re.escape(el.name)}\s+{re.escape(el.kind)}\s+1\b", text, re.M), el.name
    for b in m.bonds:
        assert f"{b.tail.label} -> {b.head.label}" in text
    assert "not assigned" in text
    assert "k = 4.0 N/m" in text


def test_listing_after_generate_shows_strokes_states_and_dependents():
    m = msd()
    eq = generate(m)
    text = listing(eq)
    # integral causality of a series MSD: Se gives effort into v, the mass receives it,
    # the spring and the damper give effort into v
    lines = {ln.split()[0]: ln for ln in text.splitlines()[1:] if ln.startswith("  b_")}
    assert lines["b_force"].endswith("effort -> v (head)")
    assert lines["b_mass"].endswith("effort -> mass (head)")
    assert lines["b_spring"].endswith("effort -> v (tail)")
    assert lines["b_damper"].endswith("effort -> v (tail)")
    states = text.split("states (2):")[1].split("derivative causality:")[0]
    assert "mass.p" in states and "spring.q" in states
    assert "derivative causality:\n  (none)" in text
    assert "torn algebraic loops:\n  (none)" in text


def test_listing_of_mechanics_model_lists_exactly_its_states_and_dependents():
    """Two rigid bodies on spherical joints (ground-b1, b1-b2 with a spring): the listing's
    state section is exactly the equations' states with their sizes, counted by hand
    (each body: angular momentum 3 + attitude quaternion 4 + COM position 3; the joint
    spring: relative quaternion 4; the bodies' translational momenta are dependent
    storages of the joints' constraints, listed as such and only they)."""
    eq = generate(pendulum_pair())
    text = listing(eq)
    for el in eq.model.elements.values():
        assert el.name in text
    assert eq.nx == 2 * (3 + 4 + 3) + 4
    states = text.split(f"states ({eq.nx}):\n")[1].split("derivative causality:")[0]
    listed = re.findall(r"^  (\S+)  \((\w+), size (\d+)\)$", states, re.M)
    # each line names the element's state variable: element.variable (b1.J.p, j2.spring.q)
    assert [n.rsplit(".", 1)[0] for n, _, _ in listed] == list(eq.state_names)
    for name, kind, size in listed:
        sl = eq.state_slices[name.rsplit(".", 1)[0]]
        assert int(size) == sl.stop - sl.start
    assert sum(int(size) for _, _, size in listed) == eq.nx
    dep = text.split("derivative causality:")[1].split("torn")[0]
    named = re.findall(r"^  (\w+) '([^']+)' \(bond (\w+)\): dependent storage", dep, re.M)
    assert sorted(named) == sorted((el.kind, el.name, el.p.bond.name) for el in eq.causality.derivative)
    assert {n for _, n, _ in named} == {"b1.m", "b2.m"}
    for link in eq.model.signals:
        assert f"{link.src.name}.{link.src_output} ~> {link.dst.name}.{link.dst_input}" in text


def test_listing_shows_torn_loops():
    m = Model("loop")
    j, node = m.add(One("i")), m.add(Zero("node"))
    m.bond(m.add(Se("E", 10.0)), j)
    m.bond(j, m.add(R("R1", 2.0)))
    m.bond(j, m.add(C("Cap", 2.0)))
    m.bond(j, node)
    m.bond(node, m.add(R("R2", 3.0)))
    m.bond(node, m.add(R("R3", 6.0)))
    eq = generate(m)
    torn = listing(eq).split("torn algebraic loops:")[1]
    (var, bond), = eq.implicit.tears
    assert f"of bond {bond} torn" in torn and "loop through" in torn


@pytest.mark.parametrize("assigned", [False, True])
def test_dot_has_every_bond_and_signal(assigned):
    m = pendulum_pair()
    if assigned:
        generate(m)
    dot = to_dot(m)
    assert dot.startswith('digraph "dp" {') and dot.rstrip().endswith("}")
    for el in m.elements.values():
        assert f'"{el.name}" [label="{el.kind}:{el.name}"' in dot
    edges = dot_edges(dot)
    bond_edges = [e for e in edges if "style=dashed" not in e[2]]
    signal_edges = [e for e in edges if "style=dashed" in e[2]]
    assert len(bond_edges) == len(m.bonds) and len(signal_edges) == len(m.signals)
    labels = {re.search(r'label="([^"]+)"', e[2]).group(1).split(" [")[0] for e in bond_edges}
    assert labels == {b.name for b in m.bonds}
    for b, (tail, head, attrs) in zip(m.bonds, bond_edges):
        assert (tail, head) == (b.tail.element.name, b.head.element.name)
        assert "lvee" in attrs and "dir=both" in attrs
        has_tee = "tee" in attrs
        assert has_tee == assigned
        if assigned:
            at_head = 'arrowhead="teelvee"' in attrs
            assert at_head == (b.effort_to is b.head)
            assert ('arrowtail="tee"' in attrs) == (b.effort_to is b.tail)
        if b.size > 1:
            assert f"[{b.size}]" in attrs


def test_dot_strokes_of_the_msd():
    m = msd()
    generate(m)
    edges = {re.search(r'label="([^"]+)"', a).group(1): a for _, _, a in dot_edges(to_dot(m))}
    assert 'arrowhead="teelvee"' in edges["b_force"]      # stroke at the junction end
    assert 'arrowhead="teelvee"' in edges["b_mass"]       # stroke at the inertia
    assert 'arrowtail="tee"' in edges["b_spring"]         # stroke at the junction end
    assert 'arrowtail="tee"' in edges["b_damper"]


def test_dot_quotes_awkward_names():
    m = Model('say "hi"')
    j = m.add(One('j"1'))
    m.bond(m.add(Se("a\\b", 1.0)), j)
    m.bond(j, m.add(R("r", 1.0)))
    dot = to_dot(m)
    assert '"j\\"1"' in dot and '"a\\\\b"' in dot


def test_render_writes_dot_without_graphviz(tmp_path, monkeypatch):
    monkeypatch.setattr(draw_module.shutil, "which", lambda name: None)
    m = msd()
    assert render(m, tmp_path / "g.dot") == [tmp_path / "g.dot"]
    with pytest.raises(BondGraphError, match="apt-get install graphviz"):
        render(m, tmp_path / "sub" / "g.svg")
    assert (tmp_path / "sub" / "g.dot").read_text() == to_dot(m)
    with pytest.raises(BondGraphError, match="unknown file type"):
        render(m, tmp_path / "g.jpeg2000")


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz 'dot' not installed")
def test_render_svg_and_png_with_graphviz(tmp_path):
    eq = generate(pendulum_pair())
    out = render(eq, tmp_path / "dp.svg")
    assert out == [tmp_path / "dp.dot", tmp_path / "dp.svg"]
    svg = (tmp_path / "dp.svg").read_text()
    assert "<svg" in svg and "b1.m" in svg
    # Graphviz drew the DOT it was given: one node group per element, one edge group per
    # bond and signal link
    assert svg.count('class="node"') == len(eq.model.elements)
    assert svg.count('class="edge"') == len(eq.model.bonds) + len(eq.model.signals)
    out = render(eq, tmp_path / "dp", formats=("png",))
    assert (tmp_path / "dp.png").read_bytes()[:4] == b"\x89PNG"


def test_listing_and_dot_tolerate_unfinished_models():
    m = Model("draft")
    j = m.add(One("j"))
    m.bond(m.add(Se("E", 1.0)), j)
    m.add(C("unbonded", 1.0))
    m.add(Input("u"))
    m.add(MSe("F", lambda s: s["x"], signal_inputs=("x",)))
    text = listing(m)
    assert "unconnected port(s) p" in text and "signal in: x" in text
    assert '"unbonded"' in to_dot(m)
    with pytest.raises(BondGraphError):
        listing(42)
