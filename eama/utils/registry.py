"""A registry of named plug-ins that discovers its package: the one mechanism behind the model
registry (eama/models/registry.py, archs) and the learner registry (eama/algo/registry.py,
learners).

A module of the registry's package registers its entry when imported; every lookup imports the
package's modules first (once), so a new file there is picked up with no other edit.
"""
from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path
from typing import Any


class Registry:
    """Entries by name, each an object with a ``cls`` attribute (the registered class).

    `what` names an entry in messages ("arch", "learner") and `key` how a config writes its name
    ("algo.name=" for a learner; empty for an arch); `package` and `folder` are
    the package whose modules register entries, and its folder (discovery walks the folder, not
    the package object, so the package may import its registry without a cycle); `error` is the
    exception type an unknown name raises."""

    def __init__(self, what: str, package: str, folder: str | Path, error: type[Exception], key: str = ""):
        self.what, self.key, self.package, self.folder, self.error = what, key, package, Path(folder), error
        self.entries: dict[str, Any] = {}  # by name, in registration order
        self._discovered = False

    def add(self, name: str, entry: Any) -> None:
        """Register `entry` under `name`; the same class again (a module imported twice) is fine,
        another class under a taken name is an error."""
        old = self.entries.get(name)
        if old is not None and _qualname(old.cls) != _qualname(entry.cls):
            raise ValueError(f"{self.what} {name!r} is already registered to {_qualname(old.cls)}")
        self.entries[name] = entry

    def remove(self, name: str) -> None:
        self.entries.pop(name, None)

    def discover(self) -> None:
        """Import every module of the package once, so each registers its entries."""
        if self._discovered:
            return
        self._discovered = True
        for mod in pkgutil.iter_modules([str(self.folder)]):
            importlib.import_module(f"{self.package}.{mod.name}")

    def names(self) -> tuple[str, ...]:
        """The registered names, in alphabetical order (whichever module registered them, and when)."""
        self.discover()
        return tuple(sorted(self.entries))

    def get(self, name: str) -> Any:
        """The entry `name`; `error` naming the registered ones otherwise."""
        self.discover()
        if name not in self.entries:
            raise self.error(f"unknown {self.what} {self.key}{name!r}; expected one of {list(self.names())}")
        return self.entries[name]


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


__all__ = ["Registry"]
