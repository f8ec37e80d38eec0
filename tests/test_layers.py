"""The direction of imports is the architecture: no module imports a higher layer
(imports inside functions included). See docs/layout.md."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "pilotbdft"
LAYER = {"bondgraph": 1, "mechanics": 2, "physiology": 2, "pilot": 3, "vehicle": 3,
         "analysis": 4, "io": 4, "plotting": 5, "jobs": 6, "cli": 7}


def _layer_of(module: str):
    parts = module.split(".")
    return LAYER.get(parts[1]) if len(parts) > 1 and parts[0] == "pilotbdft" else None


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


@pytest.mark.parametrize("path,module", list(_modules()), ids=lambda v: str(v).split("pilotbdft/")[-1])
def test_no_import_points_up(path, module):
    own = _layer_of(module)
    up = [(line, target) for line, target in _imports(path, module)
          if (_layer_of(target) or 0) > own]
    assert not up, f"{module} (layer {own}) imports higher layers: {up}"


def test_every_package_has_a_layer():
    packages = {p.parent.name for p in PKG.glob("*/__init__.py")}
    assert packages <= set(LAYER), f"packages without a layer: {packages - set(LAYER)}"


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
