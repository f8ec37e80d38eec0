"""Every module of the package is documented, every package states its public names in
`__all__`, and every public function and class carries a docstring (as python-control
does). Walks the whole package, so a new module is covered the day it lands."""
import importlib
import inspect
import pkgutil

import pytest

import pilotbdft


def _modules():
    names = ["pilotbdft"]
    for info in pkgutil.walk_packages(pilotbdft.__path__, "pilotbdft."):
        if not info.name.rsplit(".", 1)[-1].startswith("_") and info.name != "pilotbdft.__main__":
            names.append(info.name)
    return names


def _is_package(mod):
    return hasattr(mod, "__path__")


def _public(mod):
    """Names a user may take from the module: its __all__, else what it defines itself."""
    if hasattr(mod, "__all__"):
        return list(mod.__all__)
    return [n for n, v in vars(mod).items() if not n.startswith("_")
            and (inspect.isfunction(v) or inspect.isclass(v)) and v.__module__ == mod.__name__]


@pytest.mark.parametrize("name", _modules())
def test_module_is_documented(name):
    mod = importlib.import_module(name)
    assert (mod.__doc__ or "").strip(), f"{name} has no module docstring"
    if _is_package(mod):
        assert hasattr(mod, "__all__"), f"package {name} has no __all__"
    missing = []
    for attr in _public(mod):
        obj = getattr(mod, attr)  # a name in __all__ that does not exist fails here
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        doc = (obj.__doc__ or "").strip()
        # dataclasses get an auto docstring "Name(field, ...)": that is not documentation
        if not doc or doc.startswith(f"{obj.__name__}("):
            missing.append(attr)
    assert not missing, f"undocumented in {name}: {missing}"
