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


def test_every_dependency_is_listed_once():
    for group, reqs in [("dependencies", PROJECT["dependencies"]),
                        *PROJECT["optional-dependencies"].items()]:
        names = _names(reqs)
        assert len(names) == len(set(names)), f"{group} lists a package twice: {names}"


def test_test_and_benchmark_packages_are_extras_only():
    runtime = set(_names(PROJECT["dependencies"]))
    extras = {k: set(_names(v)) for k, v in PROJECT["optional-dependencies"].items()}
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
