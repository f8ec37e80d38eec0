"""Cache keys from the source code (`pilotbdft._code`), checked against what Python really
imports and against edits to a copy of the package."""
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import pilotbdft
from pilotbdft._code import source_closure, source_hash

PACKAGE = Path(pilotbdft.__file__).resolve().parent


def _loaded_after(script: str) -> set:
    """The pilotbdft modules a fresh interpreter has loaded after running `script`, less the
    packages it ran only on the way to a submodule and the helper they define their lazy
    names with (nothing a result depends on)."""
    code = script + "\nimport json, sys\nprint(json.dumps(sorted(m for m in sys.modules if m.startswith('pilotbdft'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    parents = {m.rpartition(".")[0] for m in loaded}
    return {m for m in loaded - {"pilotbdft._lazy"} if not (m in parents and (PACKAGE / "/".join(m.split(".")[1:]) / "__init__.py").exists())}


@pytest.mark.parametrize("module", ["pilotbdft.jobs.bdft", "pilotbdft.jobs.claims",
                                    "pilotbdft.jobs.activations", "pilotbdft.jobs.population",
                                    "pilotbdft.jobs.rpc_population"])
def test_closure_holds_every_module_the_import_loads(module):
    loaded = _loaded_after(f"import {module}")
    assert loaded - {"pilotbdft._code"} <= set(source_closure(module))


def test_closure_holds_every_module_building_a_model_loads():
    """Run the code, not only import it: the imports inside the functions count too."""
    loaded = _loaded_after("from pilotbdft.pilot.assembly import build_pilot_model\n"
                           "build_pilot_model(); build_pilot_model(with_pilot=False)")
    assert loaded <= set(source_closure("pilotbdft.pilot.assembly"))


def test_closure_leaves_out_code_the_job_does_not_import():
    closure = set(source_closure("pilotbdft.jobs.bdft"))
    assert not {m for m in closure if m.startswith(("pilotbdft.cli", "pilotbdft.analysis.tasks"))}


def _toy(tmp_path) -> Path:
    """A package with relative imports, an import inside a function and a lazy table."""
    root = tmp_path / "pilotbdft"
    files = {
        "__init__.py": '_API = {"run": ("pilotbdft.jobs.run", "run"), "other": "pilotbdft.other"}\n',
        "jobs/__init__.py": "",
        "jobs/run.py": "from .helpers import f\ndef run():\n    from pilotbdft.core import g\n"
                       "    from pilotbdft import __version__\n    return f() + g()\n",
        "jobs/helpers.py": "from .. import core\ndef f():\n    return 1\n",
        "core.py": "def g():\n    return 2\n",
        "other.py": "X = 1\n",
        "cli.py": "import pilotbdft.jobs.run\n",
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_toy_closure_by_hand(tmp_path):
    root = _toy(tmp_path)
    # run -> helpers (relative), core (inside the function), the package for __version__
    # (its lazy table is not followed: only the name taken counts, and it is not lazy)
    assert source_closure("pilotbdft.jobs.run", root) == [
        "pilotbdft", "pilotbdft.core", "pilotbdft.jobs.helpers", "pilotbdft.jobs.run"]
    # a plain import of a package takes all of its lazy names
    assert "pilotbdft.other" in source_closure("pilotbdft", root)


def test_hash_follows_edits_inside_the_closure_only(tmp_path):
    copy = tmp_path / "pilotbdft"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    before = source_hash("pilotbdft.jobs.bdft", copy)
    assert before == source_hash("pilotbdft.jobs.bdft", PACKAGE)

    outside = copy / "cli" / "tasks.py"
    outside.write_text(outside.read_text() + "\n# an edit outside the job's code\n")
    assert _fresh_hash("pilotbdft.jobs.bdft", copy) == before

    inside = copy / "analysis" / "steady" / "periodic.py"
    inside.write_text(inside.read_text() + "\n# an edit to the numerics\n")
    assert _fresh_hash("pilotbdft.jobs.bdft", copy) != before


def _fresh_hash(module, root):
    """The hash computed anew (the in-process one is cached per root)."""
    from pilotbdft import _code
    _code._hash.cache_clear()
    return source_hash(module, root)


def test_unknown_module_is_refused():
    with pytest.raises(ValueError, match="not a module of pilotbdft"):
        source_closure("pilotbdft.no_such_module")


def test_keys_change_with_the_code(monkeypatch):
    """The job's cache key takes the code hash: a different hash is a different key."""
    from pilotbdft.jobs import _base
    from pilotbdft.pilot.assembly import build_pilot_model
    pm = build_pilot_model(with_pilot=False)
    first = _base.model_identity(pm)
    monkeypatch.setattr(_base, "source_hash", lambda module: "0" * 64)
    assert _base.model_identity(pm) != first


def _cold(monkeypatch, cache):
    """_code as in a new process whose cache folder is `cache`."""
    from pilotbdft import _code
    monkeypatch.setenv("PILOTBDFT_CACHE_DIR", str(cache))
    monkeypatch.setattr(_code, "_PARSED", {})
    monkeypatch.setattr(_code, "_STATE", {"loaded": False, "new": False})
    _code._hash.cache_clear()
    return _code


def test_cached_imports_give_the_closure_parsed_from_scratch(tmp_path, monkeypatch):
    """The per-file import lists kept between processes: a second process reads them back
    (parsing nothing) and gets the closure and hash a parse of every file gives."""
    import ast
    copy = tmp_path / "pkg" / "pilotbdft"   # a copy: others may edit the working tree meanwhile
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    _code = _cold(monkeypatch, tmp_path)
    first = source_closure("pilotbdft.jobs.bdft", copy), source_hash("pilotbdft.jobs.bdft", copy)
    cache = tmp_path / "code" / f"imports-v{_code._CACHE_VERSION}.json"
    assert cache.is_file() and len(json.loads(cache.read_text())) == len(first[0])
    _cold(monkeypatch, tmp_path)
    monkeypatch.setattr(ast, "parse", lambda *a, **k: pytest.fail("parsed a cached file"))
    assert (source_closure("pilotbdft.jobs.bdft", copy),
            source_hash("pilotbdft.jobs.bdft", copy)) == first


def test_a_damaged_or_stale_cache_is_not_trusted(tmp_path, monkeypatch):
    """Cut-short JSON is parsed again; an edited file has a new key, so its old entry is
    never used (the entry of a file now importing one more module)."""
    copy = tmp_path / "pkg" / "pilotbdft"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    _code = _cold(monkeypatch, tmp_path / "cache")
    before = source_closure("pilotbdft.io.store", copy)
    assert "pilotbdft.bondgraph.memo" not in before
    cache = tmp_path / "cache" / "code" / f"imports-v{_code._CACHE_VERSION}.json"
    cache.write_text(cache.read_text()[:100])
    _cold(monkeypatch, tmp_path / "cache")
    assert source_closure("pilotbdft.io.store", copy) == before
    store = copy / "io" / "store.py"
    store.write_text(store.read_text() + "\ndef _f():\n    import pilotbdft.bondgraph.memo\n")
    _cold(monkeypatch, tmp_path / "cache")
    assert "pilotbdft.bondgraph.memo" in source_closure("pilotbdft.io.store", copy)
