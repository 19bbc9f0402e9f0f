"""Find cells by name through the ``graphkit.cells`` entry-point group.

Any installed distribution contributes cells by declaring, in its ``pyproject.toml``::

    [project.entry-points."graphkit.cells"]
    MyFilter = "my_package.filters:MyFilter"

graphkit's own cells register the same way. Entry points are loaded lazily, one at a time,
so listing names costs no heavy imports. Tests and embedding programs can build their own
:class:`Registry` and ``register`` classes directly.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from importlib.metadata import EntryPoint, entry_points

from graphkit.cell import Cell
from graphkit.errors import RegistryError, did_you_mean

ENTRY_POINT_GROUP = "graphkit.cells"


class Registry:
    """A name → cell class table, filled from entry points and/or explicit registration."""

    def __init__(self, entry_points_group: str | None = ENTRY_POINT_GROUP):
        self._classes: dict[str, type[Cell]] = {}
        self._entry_points: dict[str, EntryPoint] = {}
        if entry_points_group:
            for ep in entry_points(group=entry_points_group):
                self._entry_points.setdefault(ep.name, ep)

    def register(self, cls: type[Cell], name: str | None = None) -> type[Cell]:
        """Add ``cls`` under ``name`` (default ``cls.name``); usable as a decorator."""
        if not (isinstance(cls, type) and issubclass(cls, Cell)):
            raise RegistryError(f"{cls!r} is not a Cell subclass")
        key = name or cls.name
        existing = self._classes.get(key)
        if existing is not None and existing is not cls:
            raise RegistryError(f"cell name '{key}' is already registered to "
                                f"{existing.__module__}.{existing.__qualname__}")
        self._classes[key] = cls
        return cls

    def names(self) -> list[str]:
        """All registered names, sorted."""
        return sorted(set(self._classes) | set(self._entry_points))

    def __contains__(self, name: str) -> bool:
        return name in self._classes or name in self._entry_points

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> type[Cell]:
        """The class registered as ``name``; :class:`RegistryError` with suggestions if none."""
        cls = self._classes.get(name)
        if cls is not None:
            return cls
        ep = self._entry_points.get(name)
        if ep is None:
            raise RegistryError(f"unknown cell '{name}'{did_you_mean(name, self.names())}"
                                " (graphkit cells lists them)")
        try:
            cls = ep.load()
        except Exception as err:  # a broken plugin must not look like a typo
            raise RegistryError(f"cell '{name}' is registered by entry point "
                                f"'{ep.value}' but failed to load: "
                                f"{type(err).__name__}: {err}") from err
        if not (isinstance(cls, type) and issubclass(cls, Cell)):
            raise RegistryError(f"entry point '{name} = {ep.value}' is not a Cell subclass")
        self._classes[name] = cls
        return cls

    def load_all(self) -> dict[str, type[Cell] | RegistryError]:
        """Load every entry; broken ones map to their error instead of raising."""
        out: dict[str, type[Cell] | RegistryError] = {}
        for name in self.names():
            try:
                out[name] = self.get(name)
            except RegistryError as err:
                out[name] = err
        return out


def import_cell(reference: str) -> type[Cell]:
    """Load a ``module:Class`` reference (allowed only where the user opted in)."""
    module_name, _, attr = reference.partition(":")
    if not module_name or not attr:
        raise RegistryError(f"'{reference}' is not a 'module:Class' reference")
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, attr)
    except (ImportError, AttributeError) as err:
        raise RegistryError(f"cannot import '{reference}': {err}") from err
    if not (isinstance(cls, type) and issubclass(cls, Cell)):
        raise RegistryError(f"'{reference}' is not a Cell subclass")
    return cls


_default: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry built from installed entry points (created once)."""
    global _default
    if _default is None:
        _default = Registry()
    return _default
