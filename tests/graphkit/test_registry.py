"""Cells are found by name through entry points, with suggestions for typos."""

import pytest

from graphkit import Cell, Registry, RegistryError
from graphkit.builtins import Counter
from graphkit.registry import ENTRY_POINT_GROUP, default_registry, import_cell


def test_builtins_register_through_entry_points():
    reg = default_registry()
    for name in ("Constant", "Counter", "Passthrough", "Gate", "EveryN", "Print"):
        assert name in reg
    assert reg.get("Counter") is Counter


def test_unknown_name_suggests_close_names():
    with pytest.raises(RegistryError, match=r"unknown cell 'Countr'; did you mean 'Counter'"):
        default_registry().get("Countr")


def test_case_mistake_is_suggested():
    with pytest.raises(RegistryError, match=r"did you mean 'Counter'"):
        default_registry().get("counter")


def test_register_refuses_name_clash():
    reg = Registry(entry_points_group=None)

    class A(Cell):
        """A."""
        name = "Same"

    class B(Cell):
        """B."""
        name = "Same"

    reg.register(A)
    with pytest.raises(RegistryError, match="already registered"):
        reg.register(B)


def test_broken_entry_point_is_reported_not_mistaken_for_typo(monkeypatch):
    from importlib.metadata import EntryPoint
    reg = Registry(entry_points_group=None)
    reg._entry_points["Broken"] = EntryPoint("Broken", "no_such_module_xyz:Cell",
                                             ENTRY_POINT_GROUP)
    with pytest.raises(RegistryError, match=r"cell 'Broken' is registered by entry point "
                                            r"'no_such_module_xyz:Cell' but failed to load"):
        reg.get("Broken")
    assert isinstance(reg.load_all()["Broken"], RegistryError)


def test_import_cell_checks_the_target():
    assert import_cell("graphkit.builtins:Counter") is Counter
    with pytest.raises(RegistryError, match="is not a Cell subclass"):
        import_cell("os:system")
    with pytest.raises(RegistryError, match="not a 'module:Class' reference"):
        import_cell("os")
