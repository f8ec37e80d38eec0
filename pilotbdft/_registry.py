"""A registry of named entries of one kind (muscle laws, excitation axes, writers): the
extension points of the package, each one `register` call in one module."""
from __future__ import annotations

__all__ = ["Registry"]


class Registry:
    """Entries of one `kind` by name, in registration order."""

    def __init__(self, kind: str):
        self.kind, self._items = kind, {}

    def register(self, name: str, item):
        """Add (or replace) `item` under `name`; returns it."""
        self._items[name] = item
        return item

    def get(self, name: str):
        """The entry of that name; ValueError naming the known ones otherwise."""
        try:
            return self._items[name]
        except KeyError:
            raise ValueError(f"unknown {self.kind} {name!r}; known: {', '.join(self._items)}") from None

    def names(self) -> list:
        """The registered names."""
        return list(self._items)

    def pop(self, name: str):
        """Remove and return an entry (tests register toys and take them back)."""
        return self._items.pop(name)

    def __contains__(self, name) -> bool:
        return name in self._items
