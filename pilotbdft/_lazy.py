"""Public names imported on first use, so importing a package stays cheap."""
from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, table: dict):
    """(`__getattr__`, `__all__`) for `package`: `table` maps each public name to the
    module that defines it, relative to the package ("sweep") or absolute ("pilotbdft.io"),
    optionally with the attribute's own name there: ("pilotbdft.io", "load_model")."""
    def __getattr__(name):
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, attr = table[name] if isinstance(table[name], tuple) else (table[name], name)
        where = module if module.startswith("pilotbdft") else f"{package}.{module}"
        return getattr(importlib.import_module(where), attr)
    return __getattr__, sorted(table)
