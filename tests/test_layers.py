"""The direction of imports is the architecture: no module imports a higher layer
(imports inside functions included). See docs/layout.md."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "pilotbdft"
LAYER = {"bondgraph": 1, "mechanics": 2, "physiology": 2, "pilot": 3, "vehicle": 3, "io": 4,
         "analysis": 5, "plotting": 6, "jobs": 7, "cli": 8}
# the package's own top-level helpers: the cache's folders, the registry and the lazy exports
# below every layer; the code hashes beside io (they write their cache through io.files).
# `pilotbdft/__init__.py`, the public API, stands above them all.
HELPERS = {"_cache": 0, "_lazy": 0, "_registry": 0, "_code": 4}


def _layer_of(module: str):
    parts = module.split(".")
    if len(parts) < 2 or parts[0] != "pilotbdft":
        return None
    return HELPERS[parts[1]] if parts[1] in HELPERS else LAYER.get(parts[1])


def _imports(path: Path, module: str):
    pkg = module.rsplit(".", 1)[0] if path.name != "__init__.py" else module
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node.lineno, target
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        if _layer_of(module) is not None:
            yield path, module


def test_no_import_points_up():
    """Lint, one test over every module: the offending imports are all listed."""
    up = {}
    for path, module in _modules():
        own = _layer_of(module)
        bad = [(line, target) for line, target in _imports(path, module)
               if (_layer_of(target) or 0) > own]
        if bad:
            up[f"{module} (layer {own})"] = bad
    assert not up, f"modules importing higher layers: {up}"


def test_every_package_has_a_layer():
    packages = {p.parent.name for p in PKG.glob("*/__init__.py")}
    assert packages <= set(LAYER), f"packages without a layer: {packages - set(LAYER)}"
    helpers = {p.stem for p in PKG.glob("_*.py")} - {"__init__", "__main__"}
    assert helpers <= set(HELPERS), f"top-level modules without a layer: {helpers - set(HELPERS)}"


# the size limits of the layout (issue "One room per change"): one concept per module
MAX_MODULE_LINES, MAX_COMMAND_LINES = 500, 30


def test_no_module_over_the_limit():
    long = {str(p.relative_to(PKG)): n for p in PKG.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_cli_command_functions_are_thin():
    """Every command's run/register function stays under the limit: the work is in jobs/."""
    long = {}
    for path in (PKG / "cli").glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith(("run", "register")):
                if (n := node.end_lineno - node.lineno + 1) >= MAX_COMMAND_LINES:
                    long[f"{path.name}:{node.name}"] = n
    assert not long, f"CLI command functions of {MAX_COMMAND_LINES} lines or more: {long}"


# options are typed objects, not long argument lists (self and cls not counted)
MAX_PARAMETERS, MAX_PUBLIC_PARAMETERS = 10, 8


def test_no_long_argument_lists():
    """No function takes more than 10 parameters, and no public one more than 8."""
    long = {}
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                n = len(a.args) + len(a.kwonlyargs) + len(a.posonlyargs) + bool(a.vararg) + bool(a.kwarg)
                n -= bool(a.args and a.args[0].arg in ("self", "cls"))
                limit = MAX_PARAMETERS if node.name.startswith("_") else MAX_PUBLIC_PARAMETERS
                if n > limit:
                    long[f"{path.relative_to(PKG)}:{node.name}"] = n
    assert not long, f"functions over the parameter limit: {long}"


# Loops of imports within a layer that remain (each through an import inside a function);
# this set only shrinks: a loop not listed here fails, and so does one listed but gone.
KNOWN_LOOPS: set = set()


def _import_graph():
    """module -> the package's modules it imports (a package's __init__, which only hands
    names on, is no node: an import of it is not followed)."""
    files = dict((module, path) for path, module in _modules())
    packages = {m for m, p in files.items() if p.name == "__init__.py"}
    graph = {}
    for module, path in files.items():
        if module in packages:
            continue
        targets = set()
        for _, target in _imports(path, module):
            if target in files and target not in packages:
                targets.add(target)
        graph[module] = targets
    return graph


def _loops(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return set(out)


def test_no_new_import_loops():
    """Lint: modules that import each other (imports inside functions included) are a
    design to undo, not to add to; the loops left are KNOWN_LOOPS."""
    assert _loops({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == {frozenset("abc")}
    loops = _loops(_import_graph())
    new = [sorted(c) for c in loops - KNOWN_LOOPS]
    gone = [sorted(c) for c in KNOWN_LOOPS - loops]
    assert not new, f"new import loops: {new}"
    assert not gone, f"loops undone (remove them from KNOWN_LOOPS): {gone}"
