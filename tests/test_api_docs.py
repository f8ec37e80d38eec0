"""Every public name of the library layers carries a docstring (as python-control does)."""
import importlib

import pytest

PACKAGES = ("pilotbdft.bondgraph", "pilotbdft.mechanics", "pilotbdft.physiology")


@pytest.mark.parametrize("package", PACKAGES)
def test_public_names_are_documented(package):
    mod = importlib.import_module(package)
    missing = []
    for name in mod.__all__:
        doc = (getattr(mod, name).__doc__ or "").strip()
        # dataclasses get an auto docstring "Name(field, ...)": that is not documentation
        if not doc or doc.startswith(f"{name}("):
            missing.append(name)
    assert not missing, f"undocumented in {package}: {missing}"
