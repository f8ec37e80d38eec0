"""Every module of the package is documented, every package states its public names in
`__all__`, and every public function and class carries a docstring (as python-control
does). Walks the whole package, so a new module is covered the day it lands."""
import importlib
import inspect
import pkgutil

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


def _undocumented(name) -> list:
    mod = importlib.import_module(name)
    problems = [] if (mod.__doc__ or "").strip() else ["no module docstring"]
    if _is_package(mod) and not hasattr(mod, "__all__"):
        problems.append("package without __all__")
    for attr in _public(mod):
        obj = getattr(mod, attr)  # a name in __all__ that does not exist fails here
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        doc = (obj.__doc__ or "").strip()
        # dataclasses get an auto docstring "Name(field, ...)": that is not documentation
        if not doc or doc.startswith(f"{obj.__name__}("):
            problems.append(attr)
    return problems


def test_every_module_is_documented():
    """Lint, one test over every module: each problem is listed."""
    missing = {name: p for name in _modules() if (p := _undocumented(name))}
    assert not missing, f"undocumented: {missing}"
