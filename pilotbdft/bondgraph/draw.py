"""Readable text listing and Graphviz drawing of a bond graph.

`listing(model_or_eq)` prints elements (kind, size), bonds (tail -> head, and where the
causal stroke is: which end receives the effort), signal links, parameters, states,
storages in derivative causality and torn algebraic loops. `to_dot(model_or_eq)` gives
Graphviz DOT text: one node per element labelled "kind:name", one edge per bond with the
bond-graph half-arrow, the causal stroke drawn as a tee at the end that receives effort,
and signal links dashed. `render(model_or_eq, path)` writes the .dot file and, when the
Graphviz `dot` program is installed, the picture (.svg, .png or .pdf).

All three work before causality is assigned (no strokes are drawn then) and after
`generate()`. None of them changes the model.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from pilotbdft.bondgraph._core import BondGraphError
from pilotbdft.bondgraph.elements import Input, Integrator, Junction, OnePort, Storage


def _split(model_or_eq):
    """(model, equations or None) from either."""
    if hasattr(model_or_eq, "model") and hasattr(model_or_eq, "xdot"):
        return model_or_eq.model, model_or_eq
    if hasattr(model_or_eq, "elements") and hasattr(model_or_eq, "bonds"):
        return model_or_eq, None
    raise BondGraphError(f"expected a Model or Equations, got {type(model_or_eq).__name__}")


def _size(el) -> str:
    if isinstance(el, (OnePort, Junction, Input, Integrator)):
        return str(el.size)
    if el.ports:
        return ", ".join(f"{name}:{p.size}" for name, p in el.ports.items())
    return "-"


def _causality_assigned(model) -> bool:
    return bool(model.bonds) and all(b.effort_to is not None for b in model.bonds)


def _stroke(bond) -> str:
    """Where the causal stroke is: the element that receives the effort."""
    if bond.effort_to is None:
        return "-"
    end = "head" if bond.effort_to is bond.head else "tail"
    return f"effort -> {bond.effort_to.element.name} ({end})"


def _states(model, eq):
    """[(name, kind, variable, size)] of the state vector."""
    if eq is not None:
        out = []
        for name in eq.state_names:
            el = model.elements.get(name)
            sl = eq.state_slices[name]
            kind = getattr(el, "kind", "?")
            var = el.state_var
            out.append((name, kind, var, sl.stop - sl.start))
        return out
    if not _causality_assigned(model):
        return None
    out = []
    for el in model.elements.values():
        if isinstance(el, Storage) and el.integral:
            out.append((el.name, el.kind, el.state_var, el.size))
        elif isinstance(el, Integrator):
            out.append((el.name, el.kind, "x", el.size))
    return out


def _derivative(model, eq):
    if eq is not None:
        return list(eq.causality.derivative)
    if not _causality_assigned(model):
        return None
    return [el for el in model.elements.values()
            if isinstance(el, Storage) and el.p.bond is not None and not el.integral]


def listing(model_or_eq) -> str:
    """A readable text description of the graph (and of its causality, if assigned)."""
    model, eq = _split(model_or_eq)
    lines = [f"bond graph '{model.name}': {len(model.elements)} elements, "
             f"{len(model.bonds)} bonds, {len(model.signals)} signal links, "
             f"{len(model.params)} parameters"]
    rows = []
    for el in model.elements.values():
        notes = []
        open_ports = [p.name for p in el.ports.values() if p.bond is None]
        if open_ports:
            notes.append("unconnected port(s) " + ", ".join(open_ports))
        if el.signal_inputs:
            notes.append("signal in: " + ", ".join(el.signal_inputs))
        rows.append((el.name, el.kind, _size(el), "; ".join(notes)))
    lines.append("elements:")
    lines += _table(rows, ("name", "kind", "size", "notes"))
    lines.append("bonds:")
    rows = [(b.name, f"{b.tail.label} -> {b.head.label}", str(b.size), _stroke(b))
            for b in model.bonds]
    lines += _table(rows, ("bond", "tail -> head", "size", "causal stroke"))
    if model.signals:
        lines.append("signal links:")
        lines += [f"  {s.src.name}.{s.src_output} ~> {s.dst.name}.{s.dst_input}"
                  for s in model.signals]
    if model.params:
        lines.append("parameters:")
        for prm in model.params.values():
            val = prm.default.tolist()
            val = val[0] if len(val) == 1 else val
            unit = f" {prm.unit}" if prm.unit else ""
            lines.append(f"  {prm.name} = {val}{unit}")
    states = _states(model, eq)
    if states is None:
        lines.append("causality: not assigned (run generate() or assign_causality())")
        return "\n".join(lines)
    n = sum(s[3] for s in states)
    lines.append(f"states ({n}):")
    lines += [f"  {name}.{var}  ({kind}, size {size})" for name, kind, var, size in states] \
        or ["  (none)"]
    deriv = _derivative(model, eq)
    lines.append("derivative causality:")
    lines += [f"  {el.kind} '{el.name}' (bond {el.p.bond.name}): dependent storage, "
              "resolved in mass-matrix form" for el in deriv] or ["  (none)"]
    lines.append("torn algebraic loops:")
    if eq is None:
        lines.append("  (known after generate())")
    else:
        tears = eq.implicit.tears
        loops = eq.implicit.tear_loops or [None] * len(tears)
        for (var, bond), loop in zip(tears, loops):
            what = {"e": "effort", "f": "flow"}.get(var, var)
            via = f", loop through {' -> '.join(loop)}" if loop else ""
            lines.append(f"  {what} of bond {bond} torn{via}")
        if not tears:
            lines.append("  (none)")
        lines.append(f"implicit equations: {eq.implicit.method}")
    return "\n".join(lines)


def _table(rows, header):
    if not rows:
        return ["  (none)"]
    widths = [max(len(str(r[i])) for r in list(rows) + [header]) for i in range(len(header))]
    fmt = "  " + "  ".join(f"{{:<{w}}}" for w in widths)
    return [fmt.format(*header).rstrip()] + [fmt.format(*r).rstrip() for r in rows]


# --------------------------------------------------------------------------- DOT


def _q(text) -> str:
    """A quoted DOT identifier/string."""
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def to_dot(model_or_eq) -> str:
    """Graphviz DOT text of the graph.

    Bonds are edges tail -> head with a half-arrow (`lvee`) at the head. After causality
    assignment the causal stroke is a `tee` at the end that receives the effort (drawn
    nearest that node). Multibonds (size > 1) are drawn bold with their size in the
    label. Signal links are dashed arrows labelled `output -> input`."""
    model, _ = _split(model_or_eq)
    out = [f"digraph {_q(model.name)} {{",
           f"  graph [rankdir=LR, label={_q('bond graph ' + model.name)}, fontsize=12];",
           "  node [shape=plaintext, fontsize=11];",
           "  edge [fontsize=9];"]
    for el in model.elements.values():
        attrs = [f"label={_q(f'{el.kind}:{el.name}')}"]
        if isinstance(el, Junction):
            attrs.append('fontname="Helvetica-Bold"')
        elif isinstance(el, Input) or not el.ports:
            attrs.append("shape=box, style=rounded")
        out.append(f"  {_q(el.name)} [{', '.join(attrs)}];")
    for b in model.bonds:
        t, h = b.tail, b.head
        label = b.name if b.size == 1 else f"{b.name} [{b.size}]"
        attrs = [f"label={_q(label)}", "dir=both"]
        if b.effort_to is None:
            attrs += ['arrowhead="lvee"', 'arrowtail="none"']
        elif b.effort_to is h:
            attrs += ['arrowhead="teelvee"', 'arrowtail="none"']
        else:
            attrs += ['arrowhead="lvee"', 'arrowtail="tee"']
        if b.size > 1:
            attrs.append("penwidth=2")
        # port names of multiport (non-junction) elements help reading TF/GY orientation
        if len(t.element.ports) > 1 and not isinstance(t.element, Junction):
            attrs.append(f"taillabel={_q(t.name)}")
        if len(h.element.ports) > 1 and not isinstance(h.element, Junction):
            attrs.append(f"headlabel={_q(h.name)}")
        out.append(f"  {_q(t.element.name)} -> {_q(h.element.name)} [{', '.join(attrs)}];")
    for s in model.signals:
        out.append(f"  {_q(s.src.name)} -> {_q(s.dst.name)} [style=dashed, arrowhead=normal, "
                   f"color=gray40, fontcolor=gray40, label={_q(s.src_output + ' -> ' + s.dst_input)}];")
    out.append("}")
    return "\n".join(out) + "\n"


_FORMATS = ("svg", "png", "pdf")


def render(model_or_eq, path, formats=None, timeout: float = 60.0) -> list:
    """Write the DOT file for `path` and, with Graphviz installed, the picture(s).

    `path` ending in .dot/.gv writes only the DOT file; ending in .svg/.png/.pdf writes
    `<stem>.dot` and that picture; with no suffix, `<path>.dot` and `<path>.svg`.
    `formats` overrides the picture formats (e.g. ("svg", "png")). Returns the written
    paths. Without the `dot` program the DOT file is still written and a BondGraphError
    says how to install Graphviz."""
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if suffix in ("dot", "gv"):
        dot_path, default = path, ()
    elif suffix in _FORMATS:
        dot_path, default = path.with_suffix(".dot"), (suffix,)
    elif suffix == "":
        dot_path, default = path.with_suffix(".dot"), ("svg",)
    else:
        raise BondGraphError(f"render: unknown file type '.{suffix}' for {path} "
                             f"(use .dot, .gv, {', '.join('.' + f for f in _FORMATS)})")
    formats = tuple(default if formats is None else
                    ([formats] if isinstance(formats, str) else formats))
    bad = [f for f in formats if f not in _FORMATS]
    if bad:
        raise BondGraphError(f"render: unsupported format(s) {bad} (use {list(_FORMATS)})")
    text = to_dot(model_or_eq)
    try:
        dot_path.parent.mkdir(parents=True, exist_ok=True)
        dot_path.write_text(text)
    except OSError as exc:
        raise BondGraphError(f"render: cannot write {dot_path}: {exc}") from None
    written = [dot_path]
    if not formats:
        return written
    exe = shutil.which("dot")
    if exe is None:
        raise BondGraphError(
            f"render: wrote {dot_path}, but the Graphviz 'dot' program is not installed, so "
            f"no {'/'.join(formats)} was made. Install Graphviz (Debian/Ubuntu: "
            "'apt-get install graphviz'; conda: 'conda install graphviz'; macOS: "
            f"'brew install graphviz') or run 'dot -Tsvg {dot_path} -o out.svg' elsewhere")
    for fmt in formats:
        target = dot_path.with_suffix("." + fmt)
        try:
            res = subprocess.run([exe, f"-T{fmt}", str(dot_path), "-o", str(target)],
                                 capture_output=True, text=True, timeout=timeout)
        except (OSError, subprocess.SubprocessError) as exc:
            raise BondGraphError(f"render: running Graphviz dot failed: {exc}") from None
        if res.returncode != 0:
            raise BondGraphError(f"render: Graphviz dot failed on {dot_path} "
                                 f"(exit {res.returncode}): {res.stderr.strip()[:500]}")
        written.append(target)
    return written
