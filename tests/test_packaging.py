"""The declared dependencies (pyproject.toml): each listed once, nothing at run time that
only the tests or benchmarks use, and the optional ones imported only inside functions,
so `pip install . && pilotbdft bdft` works without them."""
from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
OPTIONAL = {"BondGraphTools": "BondGraphTools", "mujoco": "mujoco"}   # distribution: module


def _names(requirements):
    return [re.split(r"[\s<>=!~\[;]", r, maxsplit=1)[0].lower() for r in requirements]


def _expanded(group) -> set:
    """The distributions an extra installs, its references to other extras followed."""
    out = set()
    for req in PROJECT["optional-dependencies"][group]:
        if (m := re.fullmatch(r"pilotbdft\[(\w+)\]", req.strip())):
            out |= _expanded(m.group(1))
        else:
            out |= set(_names([req]))
    return out


def test_every_dependency_is_listed_once():
    """Across the whole file: an extra that needs another's packages names that extra."""
    names = _names(PROJECT["dependencies"]) + [
        n for reqs in PROJECT["optional-dependencies"].values() for n in _names(reqs)
        if n != "pilotbdft"]
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not twice, f"listed more than once: {twice}"


def test_test_and_benchmark_packages_are_extras_only():
    runtime = set(_names(PROJECT["dependencies"]))
    extras = {k: _expanded(k) for k in PROJECT["optional-dependencies"]}
    for dist in ("bondgraphtools", "mujoco", "pytest", "hypothesis", "sympy"):
        assert dist not in runtime, dist
    assert {"bondgraphtools", "mujoco"} <= extras["test"] and {"bondgraphtools", "mujoco"} <= extras["bench"]


def _module_level_imports(tree):
    """Top-level module names imported outside any function (run on import)."""
    def walk(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(child, ast.Import):
                yield from (a.name.split(".")[0] for a in child.names)
            elif isinstance(child, ast.ImportFrom) and not child.level and child.module:
                yield child.module.split(".")[0]
            yield from walk(child)
    return set(walk(tree))


def test_optional_packages_are_imported_only_inside_functions():
    found = {}
    for path in (ROOT / "pilotbdft").rglob("*.py"):
        eager = _module_level_imports(ast.parse(path.read_text())) & set(OPTIONAL.values())
        if eager:
            found[str(path.relative_to(ROOT))] = sorted(eager)
    assert not found, f"optional packages imported at module level: {found}"
